// NIfTI-1 and raw volume loading: files written here with known voxels.
#include "client/volume/volume.h"

#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "client/volume/transfer_function.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;

// A NIfTI-1 header laid out by hand (nifti1.h offsets), independent of the loader.
struct Header {
  int16_t ndim = 3;
  int16_t dims[3] = {4, 3, 2};
  int16_t datatype = 4;  // int16
  int16_t bitpix = 16;
  float pixdim[4] = {1, 2, 3, 4};  // qfac, then mm
  float vox_offset = 352;
  float slope = 0, inter = 0;
  uint8_t units = 2;  // mm
  int16_t sform_code = 1;
  float srow[12] = {2, 0, 0, -4, 0, 3, 0, -3, 0, 0, 4, -4};
  bool big_endian = false;
};

template <typename T>
void Put(std::vector<uint8_t>& b, size_t off, T v, bool swap) {
  uint8_t bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  std::memcpy(&b[off], bytes, sizeof(T));
}

// The header padded to vox_offset (to 352 bytes when vox_offset is not a
// plausible offset: the tests that forge it).
std::vector<uint8_t> HeaderBytes(const Header& h) {
  const bool plausible = std::isfinite(h.vox_offset) && h.vox_offset >= 348 && h.vox_offset < 1e6;
  std::vector<uint8_t> b(plausible ? static_cast<size_t>(h.vox_offset) : 352, 0);
  const bool s = h.big_endian;
  Put<int32_t>(b, 0, 348, s);
  Put<int16_t>(b, 40, h.ndim, s);
  for (int i = 0; i < 3; ++i) Put<int16_t>(b, 42 + 2 * i, h.dims[i], s);
  for (int i = 3; i < 7; ++i) Put<int16_t>(b, 42 + 2 * i, 1, s);
  Put<int16_t>(b, 70, h.datatype, s);
  Put<int16_t>(b, 72, h.bitpix, s);
  for (int i = 0; i < 4; ++i) Put<float>(b, 76 + 4 * i, h.pixdim[i], s);
  Put<float>(b, 108, h.vox_offset, s);
  Put<float>(b, 112, h.slope, s);
  Put<float>(b, 116, h.inter, s);
  b[123] = h.units;
  Put<int16_t>(b, 254, h.sform_code, s);
  for (int i = 0; i < 12; ++i) Put<float>(b, 280 + 4 * i, h.srow[i], s);
  std::memcpy(&b[344], "n+1\0", 4);
  return b;
}

template <typename T>
std::vector<uint8_t> VoxelBytes(const std::vector<T>& v, bool big_endian) {
  std::vector<uint8_t> b(v.size() * sizeof(T));
  for (size_t i = 0; i < v.size(); ++i) Put<T>(b, i * sizeof(T), v[i], big_endian);
  return b;
}

void WritePlain(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}

void WriteGz(const std::string& path, const std::vector<uint8_t>& bytes) {
  gzFile f = gzopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, bytes.data(), bytes.size()), int(bytes.size()));
  gzclose(f);
}

std::vector<uint8_t> Concat(std::vector<uint8_t> a, const std::vector<uint8_t>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Values 0..23 (i fastest) times 10, minus 50: a known linear ramp.
std::vector<int16_t> Ramp() {
  std::vector<int16_t> v(24);
  for (int i = 0; i < 24; ++i) v[i] = static_cast<int16_t>(10 * i - 50);
  return v;
}

void ExpectRampNormalised(const Volume& v) {
  ASSERT_EQ(v.voxels.size(), 24u);
  for (int n = 0; n < 24; ++n) {
    // min..max of the ramp maps to 0..255 linearly.
    EXPECT_EQ(v.voxels[n], static_cast<uint8_t>(std::lround(n * 255.0 / 23.0))) << "voxel " << n;
  }
}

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
// when it loaded.
std::string FailureOf(const Result<Volume>& r, StatusCode code) {
  EXPECT_FALSE(r.ok());
  if (r.ok()) return "";
  EXPECT_EQ(r.status().code(), code) << r.status().ToString();
  EXPECT_EQ(r.status().message().find('\n'), std::string::npos) << "one line";
  return r.status().message();
}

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

// A synthetic volume of normalised u8 voxels over data range [lo, hi].
Volume SyntheticVolume(const std::vector<uint8_t>& voxels, double lo, double hi) {
  Volume v;
  v.dims = {int(voxels.size()), 1, 1};
  v.voxels = voxels;
  v.window_low = lo;
  v.window_high = hi;
  v.source = "synthetic";
  return v;
}

TEST(TransferFunctionFile, NormalisedAndDataUnitsInterpolateLinearly) {
  const Volume v = SyntheticVolume({0, 255}, -1000, 1550);  // 10 data units per u8 step
  // Normalised 0..1 of the window -1000..1550: points at u8 entries 51 and 153.
  Result<TransferFunction> n = ParseTransferFunctionText(
      "# two points\n\n0.2 0 0 0 0\n0.6  1 0.5 0.25 0.4  # dense\n", "n.tf", v, -1000, 1550);
  ASSERT_TRUE(n.ok()) << n.status().ToString();
  EXPECT_FLOAT_EQ(n->entries()[51].w(), 0.0f);
  EXPECT_NEAR(n->entries()[102].w(), 0.2f, 1e-5);  // halfway
  EXPECT_NEAR(n->entries()[102].x(), 0.5f, 1e-5);
  EXPECT_FLOAT_EQ(n->entries()[200].w(), 0.4f);  // held after the last point
  // The same table in Hounsfield-like data units.
  Result<TransferFunction> d = ParseTransferFunctionText(
      "units data\n-490 0 0 0 0\n530 1 0.5 0.25 0.4\n", "d.tf", v, -1000, 1550);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  for (int e : {40, 51, 80, 102, 130, 153, 220})
    EXPECT_NEAR(d->entries()[e].w(), n->entries()[e].w(), 1e-5) << "entry " << e;
  // Normalised values follow the window: [0, 1] of -490..530 is the same table.
  Result<TransferFunction> w =
      ParseTransferFunctionText("0 0 0 0 0\n1 1 0.5 0.25 0.4\n", "w.tf", v, -490, 530);
  ASSERT_TRUE(w.ok());
  EXPECT_NEAR(w->entries()[102].w(), n->entries()[102].w(), 1e-5);
}

TEST(TransferFunctionFile, BadLinesNameFileAndLine) {
  const Volume v = SyntheticVolume({0, 255}, 0, 255);
  auto error = [&](const std::string& text) {
    Result<TransferFunction> r = ParseTransferFunctionText(text, "x.tf", v, 0, 255);
    EXPECT_FALSE(r.ok()) << text;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    return r.ok() ? std::string() : r.status().message();
  };
  EXPECT_EQ(error("0 0 0 0 0\n# ok\n0.5 1 1\n"), "x.tf:3: expected 'value r g b a', got 3 fields");
  EXPECT_EQ(error("0 0 0 zero 0\n"), "x.tf:1: 'zero' is not a number");
  EXPECT_EQ(error("0.5 0 0 0 0\n0.4 0 0 0 0\n"),
            "x.tf:2: values must ascend ('0.4' after a larger one)");
  EXPECT_EQ(error("0 0 0 0 1.5\n"), "x.tf:1: '1.5': colour and opacity must be in [0, 1]");
  EXPECT_EQ(error("2 0 0 0 0\n"), "x.tf:1: '2': a normalised value must be in [0, 1]");
  EXPECT_EQ(error("units kelvin\n"), "x.tf:1: expected 'units data' or 'units normalised'");
  EXPECT_EQ(error("# nothing\n"), "x.tf: no points (want lines 'value r g b a')");
  LookOptions o;
  o.tf_path = "/nonexistent/look.tf";
  EXPECT_EQ(ChooseLook(v, o).status().code(), StatusCode::kNotFound);
}

// --tf /dev/zero (size 0, never ends) is refused after 1 MiB instead of
// being read until memory runs out.
TEST(TransferFunctionFile, EndlessFileIsRefusedAtTheLimit) {
  const Volume v = SyntheticVolume({0, 255}, 0, 255);
  LookOptions o;
  o.tf_path = "/dev/zero";
  const Result<Look> look = ChooseLook(v, o);
  ASSERT_FALSE(look.ok());
  EXPECT_EQ(look.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(look.status().message(), "/dev/zero: larger than 1048576 bytes");
}

TEST(Look, PresetNames) {
  for (TfPreset p : {TfPreset::kAuto, TfPreset::kMriHead, TfPreset::kMriBrain,
                     TfPreset::kCtSoftTissue, TfPreset::kCtBone})
    EXPECT_EQ(ParseTfPreset(TfPresetName(p)).value(), p);
  EXPECT_EQ(ParseTfPreset("bone").status().message(),
            "'bone' is not auto|mri-head|mri-brain|ct-soft-tissue|ct-bone");
}

// 60% background at 0 and 3, the rest uniform over u8 100..199: the window
// is the foreground's 1st..99.5th percentile, not the whole range.
TEST(Look, HistogramWindowSkipsTheBackgroundMode) {
  std::vector<uint8_t> voxels;
  for (int i = 0; i < 6000; ++i) voxels.push_back(i % 2 ? 0 : 3);
  for (int i = 0; i < 4000; ++i) voxels.push_back(uint8_t(100 + i % 100));
  const Volume v = SyntheticVolume(voxels, 0, 255);
  const HistogramWindow h = AnalyseHistogram(v);
  EXPECT_GE(h.background_max, 3 / 255.0);
  EXPECT_LT(h.background_max, 100 / 255.0);
  EXPECT_NEAR(h.foreground_fraction, 0.4, 1e-9);
  EXPECT_NEAR(h.low, 101 / 255.0, 1.5 / 255);
  EXPECT_NEAR(h.high, 199 / 255.0, 1.5 / 255);
  Result<Look> look = ChooseLook(v);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->preset, TfPreset::kMriBrain);
  EXPECT_EQ(look->modality, "MRI");
  EXPECT_NEAR(look->window_low, 101, 1.5);
  EXPECT_NEAR(look->window_high, 199, 1.5);
  // Clear below the window, opaque-ish at its top.
  EXPECT_EQ(look->tf.MaxAlpha(0, 100), 0.0f);
  EXPECT_GT(look->tf.entries()[199].w(), 0.1f);
}

TEST(Look, HounsfieldRangeIsCtWithKnownTissueWindows) {
  const Volume ct = SyntheticVolume({0, 128, 255}, -1024, 3071);
  Result<Look> look = ChooseLook(ct);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->modality, "CT");
  EXPECT_EQ(look->preset, TfPreset::kCtBone);
  EXPECT_EQ(look->window_low, 200);
  EXPECT_EQ(look->window_high, 2000);
  const auto entry = [&](double hu) { return int(std::lround((hu + 1024) / 4095 * 255)); };
  EXPECT_EQ(look->tf.MaxAlpha(0, entry(190)), 0.0f);  // soft tissue clear under bone
  EXPECT_GT(look->tf.entries()[entry(1500)].w(), 0.05f);
  LookOptions soft;
  soft.preset = TfPreset::kCtSoftTissue;
  look = ChooseLook(ct, soft);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->window_low, -100);
  EXPECT_EQ(look->window_high, 300);
  soft.window = std::array<double, 2>{5000, 6000};
  EXPECT_EQ(ChooseLook(ct, soft).status().message(),
            "--window: 5000,6000 lies outside synthetic's data range -1024..3071");
}

// Opacities are per millimetre: half-size voxels get the alpha that gives
// the same opacity over the same distance.
TEST(Look, PresetOpacityFollowsTheVoxelSize) {
  Volume mm = SyntheticVolume({0, 255}, 0, 255);
  Volume half = mm;
  half.spacing_m = Eigen::Vector3d::Constant(0.0005);
  LookOptions o;
  o.preset = TfPreset::kMriBrain;
  o.window = std::array<double, 2>{0, 255};
  const float a1 = ChooseLook(mm, o)->tf.entries()[255].w();
  const float a05 = ChooseLook(half, o)->tf.entries()[255].w();
  EXPECT_NEAR(1 - (1 - a05) * (1 - a05), a1, 1e-5);
}

// 16-bit sources keep a voxels16 copy that resolves steps 8 bits merge.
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
TEST(Look, Colin27DefaultWindows) {
  const std::string better = "/usr/share/mricron/templates/ch2better.nii.gz";
  for (const std::string& path : {std::string(kDefaultVolumePath), better}) {
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " missing";
  }
  Result<Volume> v1 = LoadVolume(kDefaultVolumePath);
  Result<Volume> v05 = LoadVolume(better);
  ASSERT_TRUE(v1.ok() && v05.ok());
  Result<Look> l1 = ChooseLook(*v1), l05 = ChooseLook(*v05);
  ASSERT_TRUE(l1.ok() && l05.ok());
  EXPECT_EQ(l1->preset, TfPreset::kMriBrain);
  EXPECT_NEAR(l1->window_low, 11, 3);
  EXPECT_NEAR(l1->window_high, 188, 5);
  EXPECT_NEAR(l05->window_low, 62, 3);
  EXPECT_NEAR(l05->window_high, 120, 3);
}

}  // namespace
}  // namespace cvbar
