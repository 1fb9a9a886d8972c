// NIfTI-1 loading (client/volume/nifti_reader.cc, volume_file.cc): files
// written here with known voxels, and every way a header or stream can lie.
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

TEST(Nifti, ReadsPlainAndGzipped) {
  TempDir dir;
  const std::vector<uint8_t> file = Concat(HeaderBytes(Header{}), VoxelBytes(Ramp(), false));
  WritePlain(dir.File("ramp.nii"), file);
  WriteGz(dir.File("ramp.nii.gz"), file);
  for (const std::string name : {"ramp.nii", "ramp.nii.gz"}) {
    Result<Volume> v = LoadVolume(dir.File(name));
    ASSERT_TRUE(v.ok()) << v.status().ToString();
    EXPECT_EQ(v->dims, (std::array<int, 3>{4, 3, 2}));
    EXPECT_NEAR(v->spacing_m.x(), 0.002, 1e-9);
    EXPECT_NEAR(v->spacing_m.y(), 0.003, 1e-9);
    EXPECT_NEAR(v->spacing_m.z(), 0.004, 1e-9);
    EXPECT_EQ(v->source_type, VoxelType::kI16);
    EXPECT_DOUBLE_EQ(v->window_low, -50);
    EXPECT_DOUBLE_EQ(v->window_high, 180);
    EXPECT_TRUE(v->anatomical);
    EXPECT_TRUE(v->ras_from_index.isIdentity(1e-6));
    ExpectRampNormalised(*v);
    // Index order: i fastest.
    EXPECT_EQ(v->at(1, 0, 0), v->voxels[1]);
    EXPECT_EQ(v->at(0, 1, 0), v->voxels[4]);
    EXPECT_EQ(v->at(0, 0, 1), v->voxels[12]);
  }
}

TEST(Nifti, BigEndianFloatWithSlopeOffsetAndExtensionGap) {
  TempDir dir;
  Header h;
  h.big_endian = true;
  h.datatype = 16;
  h.bitpix = 32;
  h.vox_offset = 400;  // extension bytes between header and voxels
  h.slope = 2;
  h.inter = 1;
  h.units = 1;  // metres
  h.pixdim[1] = 0.5f;
  h.srow[0] = -2;  // i runs to the subject's left
  std::vector<float> raw(24);
  for (int i = 0; i < 24; ++i) raw[i] = 0.25f * i;
  WriteGz(dir.File("be.nii.gz"), Concat(HeaderBytes(h), VoxelBytes(raw, true)));
  Result<Volume> v = LoadNifti(dir.File("be.nii.gz"));
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_NEAR(v->spacing_m.x(), 0.5, 1e-9);
  EXPECT_DOUBLE_EQ(v->window_low, 1.0);                 // 2 * 0 + 1
  EXPECT_DOUBLE_EQ(v->window_high, 2 * 0.25 * 23 + 1);  // 12.5
  EXPECT_NEAR(v->ras_from_index(0, 0), -1.0, 1e-9);
  ExpectRampNormalised(*v);
}

// RGB24 and RGBA32 keep their colour; the scalar is the luma (RGB) or the
// alpha (RGBA), unwindowed.
TEST(Nifti, ReadsColourVolumes) {
  TempDir dir;
  Header h;
  h.datatype = 128;  // RGB24
  h.bitpix = 24;
  std::vector<uint8_t> rgb(24 * 3);
  for (int i = 0; i < 24; ++i) {
    rgb[3 * i] = static_cast<uint8_t>(10 * i);
    rgb[3 * i + 1] = 200;
    rgb[3 * i + 2] = static_cast<uint8_t>(255 - i);
  }
  WritePlain(dir.File("rgb.nii"), Concat(HeaderBytes(h), rgb));
  Result<Volume> a = LoadNifti(dir.File("rgb.nii"));
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->source_type, VoxelType::kRgb8);
  ASSERT_EQ(a->rgba.size(), 4u * 24);
  for (int i = 0; i < 24; ++i) {
    const int luma = (299 * 10 * i + 587 * 200 + 114 * (255 - i) + 500) / 1000;
    EXPECT_EQ(a->rgba[4 * i], 10 * i);
    EXPECT_EQ(a->rgba[4 * i + 2], 255 - i);
    EXPECT_EQ(a->rgba[4 * i + 3], luma);
    EXPECT_EQ(a->voxels[i], luma);
  }

  h.datatype = 2304;  // RGBA32
  h.bitpix = 32;
  std::vector<uint8_t> rgba(24 * 4, 7);
  for (int i = 0; i < 24; ++i) rgba[4 * i + 3] = static_cast<uint8_t>(i);
  WritePlain(dir.File("rgba.nii"), Concat(HeaderBytes(h), rgba));
  Result<Volume> b = LoadNifti(dir.File("rgba.nii"));
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ(b->rgba, rgba);
  for (int i = 0; i < 24; ++i) EXPECT_EQ(b->voxels[i], i);  // alpha, not stretched

  h.bitpix = 24;  // RGBA32 with 24 bits per voxel
  WritePlain(dir.File("bad.nii"), Concat(HeaderBytes(h), rgba));
  Result<Volume> c = LoadNifti(dir.File("bad.nii"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("bitpix"), std::string::npos) << c.status().ToString();
}

TEST(Nifti, ReadsU8AndU16) {
  TempDir dir;
  Header h;
  h.datatype = 2;
  h.bitpix = 8;
  std::vector<uint8_t> u8(24);
  for (int i = 0; i < 24; ++i) u8[i] = static_cast<uint8_t>(20 + i);
  WritePlain(dir.File("u8.nii"), Concat(HeaderBytes(h), u8));
  Result<Volume> a = LoadNifti(dir.File("u8.nii"));
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ExpectRampNormalised(*a);

  h.datatype = 512;
  h.bitpix = 16;
  std::vector<uint16_t> u16(24);
  for (int i = 0; i < 24; ++i) u16[i] = static_cast<uint16_t>(40000 + 100 * i);
  WritePlain(dir.File("u16.nii"), Concat(HeaderBytes(h), VoxelBytes(u16, false)));
  Result<Volume> b = LoadNifti(dir.File("u16.nii"));
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ(b->source_type, VoxelType::kU16);
  ExpectRampNormalised(*b);
}

TEST(Nifti, PercentileWindowClipsOutliers) {
  TempDir dir;
  std::vector<int16_t> v = Ramp();
  v[23] = 30000;  // one hot outlier
  WritePlain(dir.File("hot.nii"), Concat(HeaderBytes(Header{}), VoxelBytes(v, false)));
  VolumeLoadOptions opt;
  opt.window = VolumeLoadOptions::Window::kPercentile;
  opt.low_percentile = 0;
  opt.high_percentile = 95;
  Result<Volume> vol = LoadNifti(dir.File("hot.nii"), opt);
  ASSERT_TRUE(vol.ok()) << vol.status().ToString();
  EXPECT_LT(vol->window_high, 30000);
  EXPECT_EQ(vol->voxels[23], 255);  // clipped
  EXPECT_GT(vol->voxels[11], 100);  // the ramp keeps its contrast
  opt.high_percentile = 101;
  EXPECT_FALSE(LoadNifti(dir.File("hot.nii"), opt).ok());
}

TEST(Nifti, RejectsTruncatedFileNamingIt) {
  TempDir dir;
  std::vector<uint8_t> voxels = VoxelBytes(Ramp(), false);
  voxels.resize(12);
  WriteGz(dir.File("short.nii.gz"), Concat(HeaderBytes(Header{}), voxels));
  Result<Volume> v = LoadNifti(dir.File("short.nii.gz"));
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(v.status().message().find(
                "short.nii.gz: truncated: expected 48 voxel bytes, got 12 (36 missing)"),
            std::string::npos)
      << v.status().message();
}

TEST(Nifti, RejectsCutGzipStream) {
  TempDir dir;
  // A larger, incompressible-ish volume so that the gzip stream is long.
  Header h;
  h.dims[0] = 64;
  h.dims[1] = 64;
  h.dims[2] = 16;
  std::vector<int16_t> v(64 * 64 * 16);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<int16_t>((i * 2654435761u) >> 7);
  WriteGz(dir.File("full.nii.gz"), Concat(HeaderBytes(h), VoxelBytes(v, false)));
  std::ifstream in(dir.File("full.nii.gz"), std::ios::binary);
  std::vector<uint8_t> gz((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  gz.resize(gz.size() / 2);
  WritePlain(dir.File("cut.nii.gz"), gz);
  Result<Volume> r = LoadNifti(dir.File("cut.nii.gz"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(r.status().message().find("cut.nii.gz: truncated: expected 131072 voxel bytes, got "),
            std::string::npos)
      << r.status().message();
}

TEST(Nifti, RejectsBadFiles) {
  TempDir dir;
  EXPECT_EQ(LoadNifti(dir.File("missing.nii")).status().code(), StatusCode::kNotFound);
  EXPECT_NE(LoadNifti(dir.File("missing.nii")).status().message().find("missing.nii"),
            std::string::npos);

  WritePlain(dir.File("text.nii"), std::vector<uint8_t>(400, 'x'));
  Result<Volume> text = LoadNifti(dir.File("text.nii"));
  EXPECT_EQ(text.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(text.status().message().find("not a NIfTI-1 file"), std::string::npos);

  WritePlain(dir.File("tiny.nii"), std::vector<uint8_t>(10, 0));
  EXPECT_EQ(LoadNifti(dir.File("tiny.nii")).status().code(), StatusCode::kInvalidArgument);

  Header h;
  h.datatype = 64;  // float64
  h.bitpix = 64;
  WritePlain(dir.File("f64.nii"), Concat(HeaderBytes(h), std::vector<uint8_t>(24 * 8)));
  Result<Volume> f64 = LoadNifti(dir.File("f64.nii"));
  EXPECT_EQ(f64.status().code(), StatusCode::kUnimplemented);
  EXPECT_NE(f64.status().message().find("float64"), std::string::npos);

  Header zero;
  zero.pixdim[2] = 0;
  WritePlain(dir.File("zero.nii"), Concat(HeaderBytes(zero), VoxelBytes(Ramp(), false)));
  EXPECT_NE(LoadNifti(dir.File("zero.nii")).status().message().find("pixdim[2]"),
            std::string::npos);

  EXPECT_EQ(LoadVolume(dir.File("a.raw")).status().code(), StatusCode::kInvalidArgument);
}

// The message of a load that must fail with `code`; "" (and a test failure)

TEST(Nifti, RejectsDimsOverThe3DImageLimitBeforeAllocating) {
  TempDir dir;
  Header h;
  h.dims[0] = h.dims[1] = h.dims[2] = 16384;  // 8 TiB of int16 from a 352-byte file
  WritePlain(dir.File("huge.nii"), HeaderBytes(h));
  EXPECT_EQ(FailureOf(LoadNifti(dir.File("huge.nii")), StatusCode::kInvalidArgument),
            dir.File("huge.nii") + ": dim[1]: 16384 exceeds the 3D image limit 2048");

  // The limit is the device's: a smaller one rejects a volume that fits 2048.
  WritePlain(dir.File("ramp.nii"), Concat(HeaderBytes(Header{}), VoxelBytes(Ramp(), false)));
  VolumeLoadOptions small;
  small.max_image_dimension_3d = 3;
  EXPECT_EQ(FailureOf(LoadNifti(dir.File("ramp.nii"), small), StatusCode::kInvalidArgument),
            dir.File("ramp.nii") + ": dim[1]: 4 exceeds the 3D image limit 3");
  small.max_image_dimension_3d = 0;
  EXPECT_NE(FailureOf(LoadNifti(dir.File("ramp.nii"), small), StatusCode::kInvalidArgument)
                .find("max_image_dimension_3d"),
            std::string::npos);

  Header negative;
  negative.dims[1] = -3;
  WritePlain(dir.File("neg.nii"), HeaderBytes(negative));
  EXPECT_EQ(FailureOf(LoadNifti(dir.File("neg.nii")), StatusCode::kInvalidArgument),
            dir.File("neg.nii") + ": dim[2]: -3 must be >= 1");

  Header ndim;
  ndim.ndim = 9;
  WritePlain(dir.File("ndim.nii"), HeaderBytes(ndim));
  EXPECT_NE(FailureOf(LoadNifti(dir.File("ndim.nii")), StatusCode::kInvalidArgument)
                .find("ndim.nii: dim[0]: 9 is not in [3, 7]"),
            std::string::npos);
}

TEST(Nifti, RejectsForgedVoxOffset) {
  TempDir dir;
  const std::vector<uint8_t> voxels = VoxelBytes(Ramp(), false);
  struct Case {
    float vox_offset;
    const char* expected;
  };
  for (const Case& c : {Case{1e30f, "vox_offset: 1e+30 is past the end of the file (400 bytes)"},
                        Case{std::nanf(""), "vox_offset: nan is not a finite number"},
                        Case{INFINITY, "vox_offset: inf is not a finite number"},
                        Case{-8, "vox_offset: -8 points into the 348-byte header"},
                        Case{2e6f, "vox_offset: 2e+06 is past the end of the file (400 bytes)"},
                        Case{352.5f, "vox_offset: 352.5 is not a whole byte offset"}}) {
    Header h;
    h.vox_offset = c.vox_offset;
    WritePlain(dir.File("off.nii"), Concat(HeaderBytes(h), voxels));
    EXPECT_EQ(FailureOf(LoadNifti(dir.File("off.nii")), StatusCode::kInvalidArgument),
              dir.File("off.nii") + ": " + c.expected);
  }
  // In a .nii.gz the bound is what the compressed bytes can inflate to.
  Header h;
  h.vox_offset = 1e30f;
  WriteGz(dir.File("off.nii.gz"), Concat(HeaderBytes(h), voxels));
  EXPECT_NE(FailureOf(LoadNifti(dir.File("off.nii.gz")), StatusCode::kInvalidArgument)
                .find("off.nii.gz: vox_offset: 1e+30 is past the end of the file"),
            std::string::npos);
}

TEST(Nifti, RejectsBitpixThatContradictsTheDatatype) {
  TempDir dir;
  Header h;
  h.bitpix = 8;  // datatype 4 is int16
  WritePlain(dir.File("bitpix.nii"), Concat(HeaderBytes(h), VoxelBytes(Ramp(), false)));
  EXPECT_EQ(FailureOf(LoadNifti(dir.File("bitpix.nii")), StatusCode::kInvalidArgument),
            dir.File("bitpix.nii") + ": bitpix: 8 does not match datatype 4 (i16, 16 bits)");
}

TEST(Nifti, RejectsPlainFileShorterThanItsVoxels) {
  TempDir dir;
  std::vector<uint8_t> voxels = VoxelBytes(Ramp(), false);
  voxels.resize(12);
  WritePlain(dir.File("short.nii"), Concat(HeaderBytes(Header{}), voxels));
  EXPECT_EQ(FailureOf(LoadNifti(dir.File("short.nii")), StatusCode::kDataLoss),
            dir.File("short.nii") +
                ": truncated: vox_offset 352 + 48 voxel bytes (4x3x2 i16) = 400 bytes, the file "
                "has 364 (36 missing)");

  // Dims within the limit whose voxels (16 GiB) no file of this size holds.
  Header big;
  big.dims[0] = big.dims[1] = big.dims[2] = 2048;
  WritePlain(dir.File("big.nii"), Concat(HeaderBytes(big), voxels));
  EXPECT_NE(FailureOf(LoadNifti(dir.File("big.nii")), StatusCode::kDataLoss)
                .find("big.nii: truncated: vox_offset 352 + 17179869184 voxel bytes"),
            std::string::npos);
}

TEST(Nifti, RejectsGzipThatCannotHoldItsVoxels) {
  TempDir dir;
  Header big;
  big.dims[0] = big.dims[1] = big.dims[2] = 2048;
  WriteGz(dir.File("big.nii.gz"), Concat(HeaderBytes(big), VoxelBytes(Ramp(), false)));
  const std::string m = FailureOf(LoadNifti(dir.File("big.nii.gz")), StatusCode::kDataLoss);
  EXPECT_NE(
      m.find("big.nii.gz: truncated: vox_offset 352 + 17179869184 voxel bytes (2048x2048x2048 "
             "i16) cannot inflate from a "),
      std::string::npos)
      << m;
}

TEST(Nifti, ShortGzipStreamNamesTheMissingBytes) {
  TempDir dir;
  // 2048 x 1024 x 4 int16 = 16 MiB declared; ~64 KiB of incompressible voxels
  // delivered, so the gzip file is large enough to pass the inflation bound
  // and the stream itself has to come up short.
  Header h;
  h.dims[0] = 2048;
  h.dims[1] = 1024;
  h.dims[2] = 4;
  std::vector<int16_t> v(32768);
  uint32_t x = 12345;
  for (int16_t& s : v) s = static_cast<int16_t>((x = x * 1664525u + 1013904223u) >> 16);
  WriteGz(dir.File("cut.nii.gz"), Concat(HeaderBytes(h), VoxelBytes(v, false)));
  const std::string m = FailureOf(LoadNifti(dir.File("cut.nii.gz")), StatusCode::kDataLoss);
  EXPECT_EQ(m, dir.File("cut.nii.gz") + ": truncated: expected 16777216 voxel bytes, got 65536 (" +
                   std::to_string(16777216 - 65536) + " missing)");
}

TEST(Nifti, LoadsColin27) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  Result<Volume> v = LoadVolume(kDefaultVolumePath);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->dims, (std::array<int, 3>{181, 217, 181}));
  EXPECT_NEAR(v->spacing_m.x(), 0.001, 1e-9);
  EXPECT_NEAR(v->spacing_m.y(), 0.001, 1e-9);
  EXPECT_NEAR(v->spacing_m.z(), 0.001, 1e-9);
  EXPECT_EQ(v->source_type, VoxelType::kU8);
  EXPECT_TRUE(v->anatomical);
  EXPECT_EQ(v->voxel_count(), 181u * 217u * 181u);
  // Background corner dark, the brain around the centre much brighter.
  EXPECT_LT(v->at(2, 2, 2), 20);
  double sum = 0;
  int n = 0;
  for (int k = 70; k <= 110; k += 2)
    for (int j = 88; j <= 128; j += 2)
      for (int i = 70; i <= 110; i += 2, ++n) sum += v->at(i, j, k);
  EXPECT_GT(sum / n, 60);
}

}  // namespace
}  // namespace cvbar
