// Raw volume loading (client/volume/raw_reader.cc): sizes checked against
// the limit and the file, both byte orders, 16-bit sources kept at 16 bits.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "tests/temp_dir.h"
#include "tests/volume/volume_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/volume_files.h

TEST(RawVolume, ChecksDimsAgainstTheLimitAndTheFile) {
  TempDir dir;
  WritePlain(dir.File("v.raw"), std::vector<uint8_t>(64, 7));
  RawVolumeSpec spec;
  spec.path = dir.File("v.raw");
  spec.type = VoxelType::kU16;
  spec.dims = {65535, 65535, 1};
  EXPECT_EQ(FailureOf(LoadRawVolume(spec), StatusCode::kInvalidArgument),
            spec.path + ": raw.dims[0]: 65535 exceeds the 3D image limit 2048");
  spec.dims = {2048, 2048, 2048};
  EXPECT_EQ(FailureOf(LoadRawVolume(spec), StatusCode::kDataLoss),
            spec.path +
                ": raw.dims: header_bytes 0 + 17179869184 voxel bytes (2048x2048x2048 u16) = "
                "17179869184 bytes, the file has 64 (17179869120 missing)");
  spec.dims = {4, 4, 2};
  spec.header_bytes = 100;
  EXPECT_EQ(FailureOf(LoadRawVolume(spec), StatusCode::kInvalidArgument),
            spec.path + ": raw.header_bytes: 100 is past the end of the file (64 bytes)");
  spec.header_bytes = 0;
  Result<Volume> fits = LoadRawVolume(spec);  // exactly 64 bytes
  ASSERT_TRUE(fits.ok()) << fits.status().ToString();
  EXPECT_EQ(fits->voxel_count(), 32u);
}

TEST(RawVolume, ReadsBigEndianU16) {
  TempDir dir;
  std::vector<uint16_t> v(24);
  for (int i = 0; i < 24; ++i) v[i] = static_cast<uint16_t>(1000 + 7 * i);
  std::vector<uint8_t> bytes = Concat(std::vector<uint8_t>(16, 0xee), VoxelBytes(v, true));
  WritePlain(dir.File("v.raw"), bytes);
  RawVolumeSpec spec;
  spec.path = dir.File("v.raw");
  spec.dims = {4, 3, 2};
  spec.type = VoxelType::kU16;
  spec.big_endian = true;
  spec.header_bytes = 16;
  spec.spacing_m = {0.001, 0.002, 0.003};
  Result<Volume> vol = LoadRawVolume(spec);
  ASSERT_TRUE(vol.ok()) << vol.status().ToString();
  EXPECT_FALSE(vol->anatomical);
  EXPECT_NEAR(vol->spacing_m.z(), 0.003, 1e-12);
  ExpectRampNormalised(*vol);

  spec.dims = {4, 3, 3};
  Result<Volume> trunc = LoadRawVolume(spec);
  EXPECT_EQ(trunc.status().code(), StatusCode::kDataLoss);
  spec.dims = {0, 3, 3};
  EXPECT_EQ(LoadRawVolume(spec).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseVoxelType("i16").value(), VoxelType::kI16);
  EXPECT_FALSE(ParseVoxelType("i64").ok());
}

TEST(RawVolume, SixteenBitSourcesKeepSixteenBits) {
  TempDir dir;
  std::vector<int16_t> v(24);
  for (int i = 0; i < 24; ++i) v[i] = static_cast<int16_t>(i == 23 ? 3000 : -1000 + i);
  WritePlain(dir.File("ct.raw"), VoxelBytes(v, false));
  RawVolumeSpec spec;
  spec.path = dir.File("ct.raw");
  spec.dims = {4, 3, 2};
  spec.type = VoxelType::kI16;
  Result<Volume> vol = LoadRawVolume(spec);
  ASSERT_TRUE(vol.ok()) << vol.status().ToString();
  ASSERT_EQ(vol->voxels16.size(), 24u);
  // 1 HU apart over a 4000 HU range: the same 8-bit value, distinct 16-bit ones.
  EXPECT_EQ(vol->voxels[0], vol->voxels[1]);
  for (int i = 1; i < 23; ++i) EXPECT_GT(vol->voxels16[i], vol->voxels16[i - 1]) << i;
  EXPECT_EQ(vol->voxels16[0], 0);
  EXPECT_EQ(vol->voxels16[23], 65535);
  EXPECT_NEAR(vol->voxels16[1], 65535.0 / 4000, 1.0);
  // u8 sources have no 16-bit copy.
  std::vector<uint8_t> u8(24, 7);
  WritePlain(dir.File("u8.raw"), u8);
  spec.path = dir.File("u8.raw");
  spec.type = VoxelType::kU8;
  EXPECT_TRUE(LoadRawVolume(spec)->voxels16.empty());
}

// The default windows of both Colin27 volumes (u8 data units): the 0.5 mm
// one is skull-stripped with its maximum near 130, so the 1 mm table
// (tuned for 0..255) sits far too high on it; the histogram window does not.

}  // namespace
}  // namespace cvbar
