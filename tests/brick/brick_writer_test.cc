// The brick store writer: frames its reader would refuse, failed allocations
// and sources that fail part-way leave no temporary file, memory stays bounded
// on a large volume, bad options and paths name the problem, and raw files
// stream slice by slice.
#include "client/brick/brick_writer.h"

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

#include "client/brick/brick_store.h"
#include "tests/brick/store_files.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using namespace bricktest;  // tests/brick/store_files.h

// The writer refuses a frame its own reader would refuse, before creating
// anything (it used to write a store that then aborted the renderer).
TEST(BrickStore, WriterRefusesAnUnusableFrame) {
  Volume v = MakeVolume({8, 8, 8}, std::vector<uint8_t>(512, 7));
  v.window_low = v.window_high = 7;
  auto src = MakeVolumeSource(v);
  const std::string path = TempPath("flat.cvbs");
  Result<BrickWriteStats> st = WriteBrickStore(*src, path, BrickWriterOptions{});
  EXPECT_EQ(st.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.status().message(),
            "test: window_high: must be > window_low (with a finite span), got 7 (window_low 7)");
  EXPECT_FALSE(fs::exists(path));
}

// Names in the folder of `path` that start with its file name + ".tmp.".
std::vector<std::string> Temporaries(const std::string& path) {
  std::vector<std::string> found;
  const std::string prefix = fs::path(path).filename().string() + ".tmp.";
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path())) {
    if (e.path().filename().string().rfind(prefix, 0) == 0) found.push_back(e.path().string());
  }
  return found;
}

// A source that fails at slice `fail_at`: by an error, or by throwing
// std::bad_alloc as a failed allocation does.
class FailingSource final : public SliceSource {
 public:
  FailingSource(int fail_at, bool throws) : fail_at_(fail_at), throws_(throws) {
    meta_.dims = {64, 64, 64};
    meta_.name = "failing";
  }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    if (z == fail_at_) {
      if (throws_) throw std::bad_alloc();
      return DataLoss("failing: slice " + std::to_string(z) + ": unreadable");
    }
    std::memset(out, 100, 64 * 64);
    return OkStatus();
  }

 private:
  int fail_at_;
  bool throws_;
  Meta meta_;
};

// Issue 16 item 8: a failed allocation was an uncaught std::bad_alloc that
// left the temporary behind; now it is an error and nothing remains.
TEST(BrickStore, FailedAllocationIsAnErrorAndLeavesNoTemporary) {
  BrickWriterOptions o;
  o.brick_edge = 8;
  const std::string path = TempPath("oom.cvbs");
  FailingSource oom(40, /*throws=*/true);  // after rows of bricks were written
  Result<BrickWriteStats> st = WriteBrickStore(oom, path, o);
  EXPECT_EQ(st.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.status().message(),
            path +
                ": out of memory (the writer holds about N+2 slices of 0.0 MB each, N = 8); "
                "not written");
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(Temporaries(path).empty());
  FailingSource bad(40, /*throws=*/false);
  st = WriteBrickStore(bad, path, o);
  EXPECT_EQ(st.status().message(), "failing: slice 40: unreadable");
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(Temporaries(path).empty());
}

TEST(BrickStore, WriterMemoryStaysBounded) {
  BrickWriterOptions o;
  o.brick_edge = 32;
  auto src = MakeProceduralSource(256);
  const std::string path = TempPath("p256.cvbs");
  Result<BrickWriteStats> st = WriteBrickStore(*src, path, o);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  // Level 0 holds 34 slices of 256^2, the coarser levels a third more: about
  // 3 MB, against 16.8 MB for the whole volume.
  EXPECT_GT(st->peak_buffer_bytes, size_t(34) * 256 * 256);
  EXPECT_LT(st->peak_buffer_bytes, size_t(256) * 256 * 256 / 4);
  EXPECT_EQ(st->bricks_per_level, (std::vector<int64_t>{512, 64, 8, 1}));
  EXPECT_GT(st->black, 0);
  EXPECT_GT(st->white, 0);  // the solid core
  // Level 0 bricks against the generator itself.
  auto s = BrickStore::Open(path);
  ASSERT_TRUE(s.ok());
  std::vector<uint8_t> b;
  for (auto [bx, by, bz] : {std::array<int, 3>{0, 0, 0}, {3, 4, 2}, {7, 7, 7}, {4, 4, 4}}) {
    ASSERT_TRUE((*s)->ReadBrick(0, bx, by, bz, &b).ok());
    const BrickEntry* e = (*s)->Info(0, bx, by, bz);
    if (e->flags & (kBrickBlack | kBrickWhite)) continue;
    size_t i = 0, bad = 0;
    for (int w = 0; w < 34; ++w)
      for (int v = 0; v < 34; ++v)
        for (int u = 0; u < 34; ++u, ++i) {
          auto c = [](int q) { return std::clamp(q, 0, 255); };
          bad += b[i] !=
                 ProceduralVoxel(c(bx * 32 - 1 + u), c(by * 32 - 1 + v), c(bz * 32 - 1 + w), 256);
        }
    EXPECT_EQ(bad, 0u) << bx << "," << by << "," << bz;
  }
}

TEST(BrickStore, BadOptionsAndPathsNameTheProblem) {
  BrickWriterOptions o;
  o.brick_edge = 48;
  EXPECT_NE(o.Check().message().find("brick_edge"), std::string::npos);
  o = {};
  o.black = 0.5;
  o.white = 0.4;
  EXPECT_NE(o.Check().message().find("black"), std::string::npos);
  o = {};
  o.zstd_level = 30;
  EXPECT_NE(o.Check().message().find("zstd_level"), std::string::npos);
  auto src = MakeProceduralSource(16);
  Result<BrickWriteStats> st =
      WriteBrickStore(*src, "/nonexistent/dir/x.cvbs", BrickWriterOptions{});
  EXPECT_EQ(st.status().code(), StatusCode::kNotFound);
  EXPECT_NE(st.status().message().find("/nonexistent/dir/x.cvbs"), std::string::npos);
  EXPECT_EQ(BrickStore::Open(TempPath("missing.cvbs")).status().code(), StatusCode::kNotFound);
  WriteAll(TempPath("junk.cvbs"), std::string(300, 'x'));
  EXPECT_NE(BrickStore::Open(TempPath("junk.cvbs")).status().message().find("not a brick store"),
            std::string::npos);
}

TEST(BrickStore, RawSourceStreamsSlicesAndChecksTheSize) {
  const std::string path = TempPath("vol.raw");
  std::string bytes(8, '\0');  // header bytes
  for (int i = 0; i < 20 * 10 * 6; ++i) {
    bytes.push_back(char(i >> 8));  // big-endian u16
    bytes.push_back(char(i & 255));
  }
  WriteAll(path, bytes);
  RawVolumeSpec spec;
  spec.path = path;
  spec.dims = {20, 10, 6};
  spec.type = VoxelType::kU16;
  spec.big_endian = true;
  spec.header_bytes = 8;
  auto src = MakeRawSource(spec);
  ASSERT_TRUE(src.ok()) << src.status().ToString();
  std::vector<uint16_t> slice(200);
  ASSERT_TRUE((*src)->ReadSlice(3, reinterpret_cast<uint8_t*>(slice.data())).ok());
  EXPECT_EQ(slice[5], 605);
  spec.dims = {20, 10, 7};
  EXPECT_EQ(MakeRawSource(spec).status().code(), StatusCode::kDataLoss);
}

}  // namespace
}  // namespace cvbar
