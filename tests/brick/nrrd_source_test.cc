// The NRRD slice source (client/brick/slice_source.cc, MakeNrrdSource): a
// raw NRRD streamed slice by slice gives the slices, window and orientation
// of LoadNrrd + MakeVolumeSource; gzip loads whole; a store is written from it.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/brick/slice_source.h"
#include "client/volume/volume.h"
#include "tests/temp_dir.h"
#include "tests/volume/nrrd_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/volume_files.h, nrrd_files.h

constexpr int kX = 21, kY = 17, kZ = 9;

// A CT-like int16 volume: air -1000, a water box 0, a bone core 1200, noise.
std::vector<int16_t> Phantom() {
  std::vector<int16_t> v(kX * kY * kZ);
  uint32_t seed = 7;
  for (int z = 0; z < kZ; ++z)
    for (int y = 0; y < kY; ++y)
      for (int x = 0; x < kX; ++x) {
        const bool water = x > 3 && x < 17 && y > 2 && y < 14;
        const bool bone = water && x > 8 && x < 12 && y > 6 && y < 10;
        seed = seed * 1664525u + 1013904223u;
        v[x + kX * (y + kY * z)] = int16_t((bone    ? 1200
                                            : water ? 0
                                                    : -1000) +
                                           int((seed >> 16) % 21) - 10);
      }
  return v;
}

std::vector<uint8_t> SliceOf(SliceSource& s, int z) {
  const auto& m = s.meta();
  std::vector<uint8_t> out(size_t(m.dims[0]) * m.dims[1] * BrickVoxelBytes(m.type));
  Status st = s.ReadSlice(z, out.data());
  EXPECT_TRUE(st.ok()) << st.ToString();
  return out;
}

void ExpectSameSource(SliceSource& a, SliceSource& b) {
  EXPECT_EQ(a.meta().dims, b.meta().dims);
  EXPECT_EQ(a.meta().type, b.meta().type);
  EXPECT_EQ(a.meta().window_low, b.meta().window_low);
  EXPECT_EQ(a.meta().window_high, b.meta().window_high);
  EXPECT_EQ(a.meta().spacing_m, b.meta().spacing_m);
  EXPECT_EQ(a.meta().ras_from_index, b.meta().ras_from_index);
  EXPECT_EQ(a.meta().anatomical, b.meta().anatomical);
  for (int z = 0; z < a.meta().dims[2]; ++z)
    EXPECT_EQ(SliceOf(a, z), SliceOf(b, z)) << "slice " << z;
}

TEST(NrrdSource, RawStreamsTheSlicesLoadNrrdGives) {
  TempDir dir;
  const std::string fields = "type: short\ndimension: 3\nsizes: 21 17 9\nendian: big\n" +
                             SpaceFields(Eigen::Matrix3d::Identity(), {0.7, 0.7, 2.5}, true);
  WriteNrrd(dir.File("ct.nrrd"), fields + "encoding: raw\n", VoxelBytes(Phantom(), true));
  WriteNrrd(dir.File("gz.nrrd"), fields + "encoding: gzip\n", VoxelBytes(Phantom(), true), true);
  Result<Volume> v = LoadNrrd(dir.File("ct.nrrd"));
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_LE(v->window_low, -1010);
  EXPECT_GE(v->window_high, 1190);
  for (const char* name : {"ct.nrrd", "gz.nrrd"}) {
    SCOPED_TRACE(name);
    Result<std::unique_ptr<SliceSource>> s = MakeNrrdSource(dir.File(name));
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    std::unique_ptr<SliceSource> loaded = MakeVolumeSource(*v);
    EXPECT_EQ((*s)->meta().type, BrickVoxelType::kU16);
    ExpectSameSource(**s, *loaded);
  }
}

TEST(NrrdSource, Uint8StaysEightBitsAndBricks) {
  TempDir dir;
  std::vector<uint8_t> u8(kX * kY * kZ);
  for (size_t i = 0; i < u8.size(); ++i) u8[i] = uint8_t(40 + (i * 37) % 150);
  WritePlain(dir.File("u.raw"), u8);
  WriteNhdr(dir.File("u.nhdr"),
            "type: uchar\ndimension: 3\nsizes: 21 17 9\nencoding: raw\ndata file: u.raw\n");
  Result<std::unique_ptr<SliceSource>> s = MakeNrrdSource(dir.File("u.nhdr"));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  Result<Volume> v = LoadNrrd(dir.File("u.nhdr"));
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ((*s)->meta().type, BrickVoxelType::kU8);
  ExpectSameSource(**s, *MakeVolumeSource(*v));
  BrickWriterOptions o;
  o.brick_edge = 8;
  Result<BrickWriteStats> st = WriteBrickStore(**s, dir.File("u.cvbs"), o);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  Result<std::unique_ptr<BrickStore>> store = BrickStore::Open(dir.File("u.cvbs"));
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  EXPECT_EQ((*store)->dims(), (std::array<int, 3>{kX, kY, kZ}));
}

TEST(NrrdSource, ShortDataIsOneLineBeforeAnySlice) {
  TempDir dir;
  WritePlain(dir.File("s.raw"), std::vector<uint8_t>(100, 0));
  WriteNhdr(dir.File("s.nhdr"),
            "type: short\ndimension: 3\nsizes: 21 17 9\nencoding: raw\n"
            "endian: little\ndata file: s.raw\n");
  Result<std::unique_ptr<SliceSource>> s = MakeNrrdSource(dir.File("s.nhdr"));
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(s.status().message(), dir.File("s.raw") +
                                      ": has 100 bytes, needs 6426 (offset 0 + "
                                      "6426 voxel bytes, 21x17x9 int16)");
}

}  // namespace
}  // namespace cvbar
