// The brick store: round trips through every codec against a reference
// pyramid computed here independently, classification, bad files, the
// procedural volume and concurrent reads (the writer's own failures:
// brick_writer_test.cc).
#include "client/brick/brick_store.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <new>
#include <random>
#include <thread>

#include "client/brick/brick_writer.h"
#include "tests/brick/store_files.h"
#include "tests/brick/store_patch.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using namespace bricktest;  // tests/brick/store_files.h

// A level of the reference pyramid: voxels with clamped access.
template <typename T>
struct RefLevel {
  std::array<int, 3> d;
  std::vector<T> v;
  T at(int x, int y, int z) const {
    x = std::clamp(x, 0, d[0] - 1);
    y = std::clamp(y, 0, d[1] - 1);
    z = std::clamp(z, 0, d[2] - 1);
    return v[size_t(x) + size_t(d[0]) * (size_t(y) + size_t(d[1]) * size_t(z))];
  }
};

// The 2x2x2 box average, odd edges clamped, rounded to nearest.
template <typename T>
RefLevel<T> Halve(const RefLevel<T>& f) {
  RefLevel<T> c;
  c.d = {(f.d[0] + 1) / 2, (f.d[1] + 1) / 2, (f.d[2] + 1) / 2};
  c.v.resize(size_t(c.d[0]) * c.d[1] * c.d[2]);
  size_t i = 0;
  for (int z = 0; z < c.d[2]; ++z)
    for (int y = 0; y < c.d[1]; ++y)
      for (int x = 0; x < c.d[0]; ++x) {
        uint32_t sum = 0;
        for (int k = 0; k < 8; ++k)
          sum += f.at(2 * x + (k & 1), 2 * y + (k >> 1 & 1), 2 * z + (k >> 2));
        c.v[i++] = T((sum + 4) / 8);
      }
  return c;
}

template <typename T>
std::vector<RefLevel<T>> Pyramid(RefLevel<T> l0, int n) {
  std::vector<RefLevel<T>> p = {std::move(l0)};
  while (std::max({p.back().d[0], p.back().d[1], p.back().d[2]}) > n) p.push_back(Halve(p.back()));
  return p;
}

// Brick (bx, by, bz) with its one-voxel border, clamped at the volume edge.
template <typename T>
std::vector<T> RefBrick(const RefLevel<T>& l, int n, int bx, int by, int bz) {
  std::vector<T> b;
  for (int w = 0; w < n + 2; ++w)
    for (int v = 0; v < n + 2; ++v)
      for (int u = 0; u < n + 2; ++u)
        b.push_back(l.at(bx * n - 1 + u, by * n - 1 + v, bz * n - 1 + w));
  return b;
}

// Every brick of every level equals the reference, and its stats match.
template <typename T>
void ExpectStoreMatches(const BrickStore& store, const std::vector<RefLevel<T>>& ref, int n) {
  ASSERT_EQ(store.level_count(), int(ref.size()));
  constexpr int kShift = sizeof(T) == 2 ? 12 : 4;
  std::vector<uint8_t> got;
  for (int l = 0; l < store.level_count(); ++l) {
    const LevelEntry& le = store.level(l);
    for (int a = 0; a < 3; ++a) ASSERT_EQ(le.dims[a], ref[l].d[a]) << "level " << l;
    for (int bz = 0; bz < le.grid[2]; ++bz)
      for (int by = 0; by < le.grid[1]; ++by)
        for (int bx = 0; bx < le.grid[0]; ++bx) {
          ASSERT_TRUE(store.ReadBrick(l, bx, by, bz, &got).ok());
          const std::vector<T> want = RefBrick(ref[l], n, bx, by, bz);
          ASSERT_EQ(got.size(), want.size() * sizeof(T));
          ASSERT_EQ(std::memcmp(got.data(), want.data(), got.size()), 0)
              << "level " << l << " brick " << bx << "," << by << "," << bz;
          const BrickEntry* e = store.Info(l, bx, by, bz);
          ASSERT_NE(e, nullptr);
          EXPECT_EQ(e->min, *std::min_element(want.begin(), want.end()));
          EXPECT_EQ(e->max, *std::max_element(want.begin(), want.end()));
          double sum = 0;
          uint32_t count = 0, hist[kBrickHistogramBins] = {};
          for (int z = bz * n; z < std::min(bz * n + n, ref[l].d[2]); ++z)
            for (int y = by * n; y < std::min(by * n + n, ref[l].d[1]); ++y)
              for (int x = bx * n; x < std::min(bx * n + n, ref[l].d[0]); ++x) {
                const T v = ref[l].at(x, y, z);
                sum += v;
                ++count;
                ++hist[v >> kShift];
              }
          EXPECT_NEAR(e->mean, sum / count, 1e-3 * (sizeof(T) == 2 ? 256 : 1));
          for (int i = 0; i < kBrickHistogramBins; ++i) EXPECT_EQ(e->histogram[i], hist[i]);
        }
  }
}

TEST(BrickStore, RoundTripU8EveryCodec) {
  RefLevel<uint8_t> l0{{70, 50, 40}, {}};
  std::mt19937 rng(7);
  for (int z = 0; z < 40; ++z)
    for (int y = 0; y < 50; ++y)
      for (int x = 0; x < 70; ++x)
        l0.v.push_back(uint8_t((x * 3 + y * 5 + z * 7) % 256 ^ (rng() & 15)));
  const auto ref = Pyramid(l0, 16);
  ASSERT_EQ(ref.size(), 4u);  // 70 -> 35 -> 18 -> 9
  for (BrickCodec codec :
       {BrickCodec::kNone, BrickCodec::kLz4, BrickCodec::kZstd, BrickCodec::kPng}) {
    SCOPED_TRACE(BrickCodecName(codec));
    BrickWriterOptions o;
    o.brick_edge = 16;
    o.codec = codec;
    o.black = 0;  // every brick keeps its payload
    o.white = 1;
    const std::string path = TempPath(std::string("u8_") + BrickCodecName(codec) + ".cvbs");
    auto src = MakeVolumeSource(MakeVolume(l0.d, l0.v));
    Result<BrickWriteStats> st = WriteBrickStore(*src, path, o);
    ASSERT_TRUE(st.ok()) << st.status().ToString();
    EXPECT_EQ(st->bricks_per_level, (std::vector<int64_t>{5 * 4 * 3, 3 * 2 * 2, 2 * 1 * 1, 1}));
    Result<std::unique_ptr<BrickStore>> s = BrickStore::Open(path);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ((*s)->voxel_type(), BrickVoxelType::kU8);
    ExpectStoreMatches(**s, ref, 16);
  }
}

TEST(BrickStore, RoundTripU16EveryCodec) {
  RefLevel<uint16_t> l0{{37, 20, 18}, {}};
  std::mt19937 rng(9);
  for (size_t i = 0; i < size_t(37 * 20 * 18); ++i) l0.v.push_back(uint16_t(rng()));
  std::vector<uint8_t> v8(l0.v.size());
  const auto ref = Pyramid(l0, 8);
  for (BrickCodec codec :
       {BrickCodec::kNone, BrickCodec::kLz4, BrickCodec::kZstd, BrickCodec::kPng}) {
    SCOPED_TRACE(BrickCodecName(codec));
    BrickWriterOptions o;
    o.brick_edge = 8;
    o.codec = codec;
    o.black = 0;
    o.white = 1;
    const std::string path = TempPath(std::string("u16_") + BrickCodecName(codec) + ".cvbs");
    auto src = MakeVolumeSource(MakeVolume(l0.d, v8, l0.v));
    ASSERT_TRUE(WriteBrickStore(*src, path, o).ok());
    Result<std::unique_ptr<BrickStore>> s = BrickStore::Open(path);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ((*s)->voxel_type(), BrickVoxelType::kU16);
    ExpectStoreMatches(**s, ref, 8);
  }
}

// v = 10 (x odd) + 20 (y odd) + 40 (z odd): every 2x2x2 block averages to 35;
// along the odd x edge (x = 4 paired with itself) the x term drops out: 30.
TEST(BrickStore, PyramidAveragesKnownPattern) {
  const std::array<int, 3> d = {5, 4, 4};
  std::vector<uint8_t> v;
  for (int z = 0; z < 4; ++z)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 5; ++x) v.push_back(uint8_t(10 * (x % 2) + 20 * (y % 2) + 40 * (z % 2)));
  BrickWriterOptions o;
  o.brick_edge = 4;
  o.black = 0;
  o.white = 1;
  const std::string path = TempPath("pattern.cvbs");
  auto src = MakeVolumeSource(MakeVolume(d, v));
  ASSERT_TRUE(WriteBrickStore(*src, path, o).ok());
  auto s = BrickStore::Open(path);
  ASSERT_TRUE(s.ok());
  ASSERT_EQ((*s)->level_count(), 2);
  EXPECT_EQ((*s)->level(1).dims[0], 3);
  std::vector<uint8_t> b;
  ASSERT_TRUE((*s)->ReadBrick(1, 0, 0, 0, &b).ok());
  auto at = [&](int x, int y, int z) {
    return int(b[size_t(x + 1) + 6 * (size_t(y + 1) + 6 * size_t(z + 1))]);
  };
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y) {
      EXPECT_EQ(at(0, y, z), 35);
      EXPECT_EQ(at(1, y, z), 35);
      EXPECT_EQ(at(2, y, z), 30);
      EXPECT_EQ(at(3, y, z), 30);  // border beyond the edge: clamped to x = 2
    }
}

// Five bricks along x with constant values 0, 0, 2, 128, 253 (N = 16).
TEST(BrickStore, BlackWhiteClassificationFollowsTheLimits) {
  const std::array<int, 3> d = {80, 16, 16};
  const uint8_t level[5] = {0, 0, 2, 128, 253};
  std::vector<uint8_t> v;
  for (int z = 0; z < 16; ++z)
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 80; ++x) v.push_back(level[x / 16]);
  auto flags = [&](double black, double white) {
    BrickWriterOptions o;
    o.brick_edge = 16;
    o.black = black;
    o.white = white;
    const std::string path = TempPath("bw.cvbs");
    auto src = MakeVolumeSource(MakeVolume(d, v));
    EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
    auto s = BrickStore::Open(path);
    EXPECT_TRUE(s.ok());
    std::vector<int> f;
    for (int x = 0; x < 5; ++x) f.push_back((*s)->Info(0, x, 0, 0)->flags);
    std::vector<uint8_t> b;
    EXPECT_TRUE((*s)->ReadBrick(0, 2, 0, 0, &b).ok());
    EXPECT_EQ(b[1 + 18 * (1 + 18 * 1)], 2);  // an own voxel (black bricks: their mean)
    EXPECT_EQ((*s)->Info(0, 4, 0, 0)->mean, 253.0f);
    return f;
  };
  // Defaults 1 % (2.55) and 99 % (252.45). Brick 0 and its borders are all 0:
  // empty; brick 1 borders brick 2 (value 2): black, not empty.
  EXPECT_EQ(flags(0.01, 0.99), (std::vector<int>{kBrickBlack | kBrickEmpty, kBrickBlack,
                                                 kBrickBlack, 0, kBrickWhite}));
  // 0.5 % (1.275) and 99.5 % (253.7): brick 2 and 4 keep their payloads.
  EXPECT_EQ(flags(0.005, 0.995),
            (std::vector<int>{kBrickBlack | kBrickEmpty, kBrickBlack, 0, 0, 0}));
}

std::string WriteSmallStore(const std::string& name, BrickCodec codec = BrickCodec::kLz4) {
  std::vector<uint8_t> v;
  for (int i = 0; i < 40 * 30 * 20; ++i) v.push_back(uint8_t(40 + (i * 37) % 200));
  BrickWriterOptions o;
  o.brick_edge = 8;
  o.codec = codec;
  const std::string path = TempPath(name);
  auto src = MakeVolumeSource(MakeVolume({40, 30, 20}, v));
  EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
  return path;
}

TEST(BrickStore, TruncatedFileIsRefused) {
  const std::string path = WriteSmallStore("trunc.cvbs");
  const std::string bytes = ReadAll(path);
  WriteAll(path, bytes.substr(0, bytes.size() - 100));
  auto s = BrickStore::Open(path);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(s.status().message(), path + ": truncated: " + std::to_string(bytes.size() - 100) +
                                      " of " + std::to_string(bytes.size()) + " bytes");
  WriteAll(path, bytes.substr(0, 100));
  s = BrickStore::Open(path);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("truncated: 100 bytes"), std::string::npos);
}

TEST(BrickStore, FlippedByteNamesTheBrickAndOthersStillRead) {
  const std::string path = WriteSmallStore("flip.cvbs");
  uint64_t offset = 0;
  {
    auto s = BrickStore::Open(path);
    ASSERT_TRUE(s.ok());
    const BrickEntry* e = (*s)->Info(0, 3, 2, 1);
    ASSERT_GT(e->compressed_bytes, 10u);
    offset = e->offset + e->compressed_bytes / 2;
  }
  std::string bytes = ReadAll(path);
  bytes[offset] = char(bytes[offset] ^ 0x40);
  WriteAll(path, bytes);
  auto s = BrickStore::Open(path);  // the index is intact
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::vector<uint8_t> b;
  Status st = (*s)->ReadBrick(0, 3, 2, 1, &b);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(), path + ": brick (level 0, 3, 2, 1): checksum mismatch");
  EXPECT_EQ((*s)->VerifyChecksums().message(), st.message());
  EXPECT_TRUE((*s)->ReadBrick(0, 2, 2, 1, &b).ok());
  EXPECT_TRUE((*s)->ReadBrick(1, 1, 1, 0, &b).ok());
}

// Patches a header field and re-seals the header CRC, so the count checks
// themselves are what refuses the file (the index is mmapped, never copied;
// ReadBrick allocates raw_bytes, which Open pins to (N+2)^3).
Status OpenPatched(const std::string& path, const std::function<void(FileHeader*)>& patch) {
  const std::string out = path + ".patched";
  WriteAll(out, testing_util::ResealedStore(ReadAll(path), patch));
  return BrickStore::Open(out).status();
}

TEST(BrickStore, CorruptedCountsAreRefusedBeforeUse) {
  const std::string path = WriteSmallStore("count.cvbs");
  Status st = OpenPatched(path, [](FileHeader* h) { h->brick_count = uint64_t(1) << 40; });
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), path +
                              ".patched: header field brick_count: 1099511627776 does not match "
                              "the dims (" +
                              std::to_string(60 + 12 + 2 + 1) + " bricks)");
  st = OpenPatched(path, [](FileHeader* h) { h->level_count = 0x7fffffff; });
  EXPECT_NE(st.message().find("level_count: 2147483647 does not match"), std::string::npos);
  st = OpenPatched(path, [](FileHeader* h) { h->index_offset = h->file_bytes - 64; });
  EXPECT_NE(st.message().find("index_offset"), std::string::npos) << st.message();
  st = OpenPatched(path, [](FileHeader* h) { h->brick_edge = 12; });
  EXPECT_NE(st.message().find("brick_edge: 12 is not a power of 2"), std::string::npos);
  // Unsealed: the header CRC catches a flipped dim.
  std::string bytes = ReadAll(path);
  bytes[offsetof(FileHeader, dims)] ^= 1;
  WriteAll(path, bytes);
  EXPECT_EQ(BrickStore::Open(path).status().message(), path + ": header checksum mismatch");
}

TEST(BrickStore, IndexChecksumCatchesAnEditedEntry) {
  const std::string path = WriteSmallStore("index.cvbs");
  std::string bytes = ReadAll(path);
  FileHeader h;
  std::memcpy(&h, bytes.data(), sizeof(h));
  bytes[h.index_offset + sizeof(BrickEntry) * 5 + offsetof(BrickEntry, mean)] ^= 0x10;
  WriteAll(path, bytes);
  EXPECT_EQ(BrickStore::Open(path).status().message(), path + ": index checksum mismatch");
}

// The fields the renderer takes as they are (issue 16 item 6: an equal
// window reached a CVBAR_CHECK in the transfer function): each bad value is
// refused by Open, naming the field, with the header CRC resealed.
TEST(BrickStore, HeaderFrameFieldsAreValidated) {
  const std::string path = WriteSmallStore("frame.cvbs");
  const std::string p = path + ".patched: header field ";
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    std::function<void(FileHeader*)> patch;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](FileHeader* h) { h->window_low = h->window_high = 40; },
       "window_high: must be > window_low (with a finite span), got 40 (window_low 40)"},
      {[](FileHeader* h) { h->window_low = 300; },
       "window_high: must be > window_low (with a finite span), got 255 (window_low 300)"},
      {[&](FileHeader* h) { h->window_high = nan; }, "window_high: must be finite, got nan"},
      {[&](FileHeader* h) { h->window_low = -inf; }, "window_low: must be finite, got -inf"},
      {[](FileHeader* h) { h->window_low = -1e308, h->window_high = 1e308; },
       "window_high: must be > window_low (with a finite span), got 1e+308 (window_low -1e+308)"},
      {[](FileHeader* h) { h->ras_from_index[8] = 0; },  // z axis gone: singular
       "ras_from_index: singular, determinant 0 (magnitude must be >= 9.9999999999999995e-07)"},
      {[](FileHeader* h) {  // two equal columns
         for (int r = 0; r < 3; ++r) h->ras_from_index[3 * r + 1] = h->ras_from_index[3 * r];
       },
       "ras_from_index: singular, determinant 0 (magnitude must be >= 9.9999999999999995e-07)"},
      {[&](FileHeader* h) { h->ras_from_index[4] = nan; },
       "ras_from_index[4]: must be finite, got nan"},
      {[](FileHeader* h) { h->spacing_m[1] = 0; }, "spacing_m[1]: must be finite and > 0, got 0"},
      {[&](FileHeader* h) { h->spacing_m[2] = nan; },
       "spacing_m[2]: must be finite and > 0, got nan"},
      {[&](FileHeader* h) { h->spacing_m[0] = inf; },
       "spacing_m[0]: must be finite and > 0, got inf"},
      {[](FileHeader* h) { h->spacing_m[0] = -0.001; },
       "spacing_m[0]: must be finite and > 0, got -0.001"},
      {[](FileHeader* h) { h->anatomical = 7; }, "anatomical: 7 (0 or 1)"},
      {[&](FileHeader* h) { h->white_limit = float(nan); },
       "black_limit: needs 0 <= black_limit <= white_limit <= 1, got 0.0099999997764825821 and "
       "nan"},
      {[](FileHeader* h) { h->border = 2; }, "border: 2 (expected 1)"},
  };
  for (const Case& c : cases) {
    const Status st = OpenPatched(path, c.patch);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << c.message;
    EXPECT_EQ(st.message(), p + c.message);
  }
  // The file itself is fine.
  EXPECT_TRUE(BrickStore::Open(path).ok());
}

// 2^24 voxels per axis in bricks of 4: 2^22 bricks per axis, 2^66 in all,
// which wrapped around in the unchecked uint64 product.
TEST(BrickStore, BrickCountProductOverflowIsRefused) {
  const std::string path = WriteSmallStore("overflow.cvbs");
  const Status st = OpenPatched(path, [](FileHeader* h) {
    h->dims[0] = h->dims[1] = h->dims[2] = 1 << 24;
    h->brick_edge = 4;
    h->level_count = 23;
  });
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), path +
                              ".patched: header field dims: the brick grids (16777216 x 16777216 "
                              "x 16777216 voxels, N = 4) count more than 2^64 bricks");
  // And one that does not overflow is still checked against the file.
  const Status big = OpenPatched(path, [](FileHeader* h) {
    h->dims[0] = h->dims[1] = 1 << 20;
    h->dims[2] = 1;
    h->brick_edge = 512;
    h->level_count = 12;
  });
  // 2048^2 + 1024^2 + ... + 1 = (4^12 - 1) / 3 bricks.
  EXPECT_EQ(
      big.message(),
      path + ".patched: header field brick_count: 75 does not match the dims (5592405 bricks)");
}

// Patches index entries and reseals both CRCs: the per-entry checks are what
// refuse the file.
Status OpenPatchedIndex(const std::string& path, const std::function<void(BrickEntry*)>& patch) {
  const std::string out = path + ".patched";
  WriteAll(out, testing_util::ResealedStore(
                    ReadAll(path), [](FileHeader*) {}, patch));
  return BrickStore::Open(out).status();
}

TEST(BrickStore, EntryPayloadSizesAndFlagsAreBounded) {
  const std::string path = WriteSmallStore("entries.cvbs");
  uint64_t file_bytes = 0;
  int target = -1;
  {
    auto s = BrickStore::Open(path);
    ASSERT_TRUE(s.ok());
    file_bytes = (*s)->header().file_bytes;
    for (uint64_t i = 0; i < (*s)->brick_count() && target < 0; ++i)
      if ((*s)->entry(i).compressed_bytes > 0) target = int(i);
    ASSERT_GE(target, 0);
  }
  const std::string name = [&] {
    auto s = BrickStore::Open(path);
    const BrickEntry& e = (*s)->entry(uint64_t(target));
    return path + ".patched: brick (level " + std::to_string(e.level) + ", " + std::to_string(e.x) +
           ", " + std::to_string(e.y) + ", " + std::to_string(e.z) + ")";
  }();
  // A payload that reaches the end of the file: inside it, but far more than
  // any codec makes of (8+2)^3 bytes.
  Status st = OpenPatchedIndex(path, [&](BrickEntry* e) {
    e[target].compressed_bytes = uint32_t(file_bytes - e[target].offset);
  });
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), name + ": compressed_bytes " +
                              std::to_string(file_bytes -
                                             [&] {
                                               auto s = BrickStore::Open(path);
                                               return (*s)->entry(uint64_t(target)).offset;
                                             }()) +
                              " for a lz4 payload of 1000 raw bytes");
  st = OpenPatchedIndex(path, [&](BrickEntry* e) { e[target].codec = uint8_t(BrickCodec::kNone); });
  EXPECT_NE(st.message().find(": compressed_bytes "), std::string::npos) << st.message();
  EXPECT_NE(st.message().find(" for a none payload of 1000 raw bytes"), std::string::npos);
  st = OpenPatchedIndex(path, [&](BrickEntry* e) { e[target].flags = 0x40; });
  EXPECT_EQ(st.message(), name + ": flags 64");
}

// A PNG payload of the right size but RGBA 16 bits would decode into 8x the
// brick, allocated by the decoder: the IHDR is checked first.
TEST(BrickCodecs, PngOfAnotherPixelFormatIsRefusedBeforeDecoding) {
  const int e = 6;
  std::vector<uint8_t> raw(size_t(e) * e * e);
  std::vector<uint8_t> png;
  ASSERT_TRUE(
      EncodeBrick(BrickCodec::kPng, raw.data(), raw.size(), e, BrickVoxelType::kU8, 3, &png).ok());
  png[24] = 16;  // bit depth
  png[25] = 6;   // RGBA
  std::vector<uint8_t> out(raw.size());
  const Status st = DecodeBrick(BrickCodec::kPng, png.data(), png.size(), e, BrickVoxelType::kU8,
                                out.data(), out.size());
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(), "png: not 8-bit grey (bit depth 16, colour type 6)");
  png[24] = 8, png[25] = 0;
  EXPECT_EQ(DecodeBrick(BrickCodec::kPng, png.data(), png.size(), e, BrickVoxelType::kU16,
                        out.data(), out.size())
                .message(),
            "png: not 16-bit grey (bit depth 8, colour type 0)");
}

TEST(BrickStore, ConcurrentReadsAgree) {
  const std::string path = WriteSmallStore("threads.cvbs", BrickCodec::kZstd);
  auto s = BrickStore::Open(path);
  ASSERT_TRUE(s.ok());
  const BrickStore& store = **s;
  std::vector<std::vector<uint8_t>> want(store.brick_count());
  for (uint64_t i = 0; i < store.brick_count(); ++i) {
    const BrickEntry& e = store.entry(i);
    ASSERT_TRUE(store.ReadBrick(e.level, int(e.x), int(e.y), int(e.z), &want[i]).ok());
  }
  std::atomic<int> mismatches{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      std::vector<uint8_t> b;
      for (int round = 0; round < 5; ++round)
        for (uint64_t k = 0; k < store.brick_count(); ++k) {
          const uint64_t i = (k + uint64_t(t) * 7) % store.brick_count();
          const BrickEntry& e = store.entry(i);
          if (!store.ReadBrick(e.level, int(e.x), int(e.y), int(e.z), &b).ok() || b != want[i])
            ++mismatches;
        }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST(BrickStore, ProceduralVolumeIsDeterministic) {
  EXPECT_EQ(ProceduralVoxel(32, 32, 32, 64), 255);  // the core
  EXPECT_EQ(ProceduralVoxel(32, 32, 47, 64), 255);
  EXPECT_EQ(ProceduralVoxel(0, 0, 0, 64), 0);  // outside the ball
  const uint8_t shell = ProceduralVoxel(32, 32, 50, 64);
  EXPECT_TRUE((shell >= 60 && shell < 92) || (shell >= 200 && shell < 232)) << int(shell);
  EXPECT_EQ(ProceduralVoxel(5, 40, 33, 64), ProceduralVoxel(5, 40, 33, 64));
  BrickWriterOptions o;
  o.brick_edge = 16;
  auto a = MakeProceduralSource(64);
  auto b = MakeProceduralSource(64);
  ASSERT_TRUE(WriteBrickStore(*a, TempPath("p1.cvbs"), o).ok());
  ASSERT_TRUE(WriteBrickStore(*b, TempPath("p2.cvbs"), o).ok());
  const std::string one = ReadAll(TempPath("p1.cvbs"));
  EXPECT_GT(one.size(), 4096u);
  EXPECT_TRUE(one == ReadAll(TempPath("p2.cvbs")));  // byte for byte
}

// A decoder is handed the brick size the index promises; a payload of any
// other size is refused (PNG: from its header, before decoding).
TEST(BrickCodecs, WrongSizedPayloadsAreRefused) {
  std::vector<uint8_t> raw(10 * 10 * 10);
  for (size_t i = 0; i < raw.size(); ++i) raw[i] = uint8_t(i * 7);
  std::vector<uint8_t> out(12 * 12 * 12), enc;
  ASSERT_TRUE(
      EncodeBrick(BrickCodec::kPng, raw.data(), raw.size(), 10, BrickVoxelType::kU8, 3, &enc).ok());
  Status st = DecodeBrick(BrickCodec::kPng, enc.data(), enc.size(), 12, BrickVoxelType::kU8,
                          out.data(), out.size());
  EXPECT_EQ(st.message(), "png: not a 12 x 144 image");
  out.resize(raw.size());
  ASSERT_TRUE(DecodeBrick(BrickCodec::kPng, enc.data(), enc.size(), 10, BrickVoxelType::kU8,
                          out.data(), out.size())
                  .ok());
  EXPECT_EQ(out, raw);
  for (BrickCodec c : {BrickCodec::kLz4, BrickCodec::kZstd}) {
    ASSERT_TRUE(EncodeBrick(c, raw.data(), raw.size(), 10, BrickVoxelType::kU8, 3, &enc).ok());
    std::vector<uint8_t> big(12 * 12 * 12);
    EXPECT_EQ(
        DecodeBrick(c, enc.data(), enc.size(), 12, BrickVoxelType::kU8, big.data(), big.size())
            .code(),
        StatusCode::kDataLoss)
        << BrickCodecName(c);
  }
}

}  // namespace
}  // namespace cvbar

namespace cvbar {
namespace {

// A block's range covers its own voxels and the one-voxel margin a
// trilinear sample inside it reads, no more.
TEST(BrickBlockRanges, CoverOwnVoxelsAndTheMargin) {
  const int n = 16, s = n + 2;  // 2 x 2 x 2 blocks of 8^3
  ASSERT_EQ(BrickBlocksPerAxis(n), 2);
  std::vector<uint8_t> brick(size_t(s) * s * s, 10);
  // Stored (9, 1, 1) is own voxel (8, 0, 0): block x = 1, and in block
  // x = 0's margin (its samples reach stored x = 9).
  brick[9 + s * (1 + s * 1)] = 200;
  std::vector<uint16_t> r;
  BrickBlockRanges(brick.data(), n, BrickVoxelType::kU8, &r);
  ASSERT_EQ(r.size(), 16u);
  auto max_of = [&](int x, int y, int z) { return r[2 * (x + 2 * (y + 2 * z)) + 1]; };
  EXPECT_EQ(max_of(0, 0, 0), 200);
  EXPECT_EQ(max_of(1, 0, 0), 200);
  EXPECT_EQ(max_of(0, 1, 0), 10);
  EXPECT_EQ(max_of(1, 0, 1), 10);
  for (size_t i = 0; i < r.size(); i += 2) EXPECT_EQ(r[i], 10);
  // 16 bits, and a 4-voxel brick is one block.
  std::vector<uint16_t> wide(size_t(6) * 6 * 6, 1000);
  wide[3 + 6 * (3 + 6 * 3)] = 60000;
  BrickBlockRanges(reinterpret_cast<const uint8_t*>(wide.data()), 4, BrickVoxelType::kU16, &r);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0], 1000);
  EXPECT_EQ(r[1], 60000);
}

}  // namespace
}  // namespace cvbar
