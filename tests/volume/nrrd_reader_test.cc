// NRRD loading (client/volume/nrrd_header.cc, nrrd_reader.cc): files written
// here (attached raw and gzip, detached, LPS and RAS, oblique directions, both
// byte orders) checked against the NIfTI load of the same voxels, and every
// bad header a one-line error naming the file and the field.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "client/volume/nrrd.h"
#include "client/volume/volume.h"
#include "tests/temp_dir.h"
#include "tests/volume/nrrd_files.h"
#include "tests/volume/volume_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/volume_files.h, nrrd_files.h

const std::string kRampFields = "type: short\ndimension: 3\nsizes: 4 3 2\n";

void ExpectSameVolume(const Volume& a, const Volume& b) {
  EXPECT_EQ(a.dims, b.dims);
  EXPECT_EQ(a.voxels, b.voxels);
  EXPECT_EQ(a.voxels16, b.voxels16);
  EXPECT_NEAR((a.spacing_m - b.spacing_m).norm(), 0, 1e-9);
  EXPECT_NEAR((a.ras_from_index - b.ras_from_index).norm(), 0, 1e-6) << a.ras_from_index << "\nvs\n"
                                                                     << b.ras_from_index;
  EXPECT_EQ(a.anatomical, b.anatomical);
  EXPECT_EQ(a.window_low, b.window_low);
  EXPECT_EQ(a.window_high, b.window_high);
  EXPECT_EQ(a.source_type, b.source_type);
}

TEST(Nrrd, LpsRawEqualsTheNiftiOfTheSameVoxels) {
  TempDir dir;
  // NIfTI sform (RAS): x to the left (-2 mm), y posterior (-3 mm), z up (4 mm).
  Header h;
  const float srow[12] = {-2, 0, 0, 0, 0, -3, 0, 0, 0, 0, 4, 0};
  std::copy(srow, srow + 12, h.srow);
  h.pixdim[1] = 2, h.pixdim[2] = 3, h.pixdim[3] = 4;
  WritePlain(dir.File("r.nii"), Concat(HeaderBytes(h), VoxelBytes(Ramp(), false)));
  // The same in LPS: the x and y vectors flip sign, +2 and +3.
  WriteNrrd(dir.File("r.nrrd"),
            kRampFields +
                "encoding: raw\nendian: little\nspace: left-posterior-superior\n"
                "space directions: (2,0,0) (0,3,0) (0,0,4)\nspace origin: (0,0,0)\n"
                "kinds: domain domain domain\nmy key:=with: colon\n",
            VoxelBytes(Ramp(), false));
  Result<Volume> nii = LoadNifti(dir.File("r.nii"));
  Result<Volume> nrrd = LoadVolume(dir.File("r.nrrd"));
  ASSERT_TRUE(nii.ok()) << nii.status().ToString();
  ASSERT_TRUE(nrrd.ok()) << nrrd.status().ToString();
  ExpectRampNormalised(*nrrd);
  EXPECT_EQ(nrrd->voxels16.size(), 24u) << "int16 stays 16-bit";
  EXPECT_EQ(nrrd->source_type, VoxelType::kI16);
  EXPECT_EQ(nrrd->window_low, -50);
  EXPECT_EQ(nrrd->window_high, 180);
  // A patient's left (LPS +x) is RAS -x, as in the NIfTI.
  EXPECT_EQ(nrrd->ras_from_index.col(0), Eigen::Vector3d(-1, 0, 0));
  ExpectSameVolume(*nrrd, *nii);
}

TEST(Nrrd, GzipBigEndianFloatObliqueRas) {
  TempDir dir;
  std::vector<float> v(24);
  for (int i = 0; i < 24; ++i) v[i] = 0.25f * float(i) - 1.0f;
  const Eigen::Matrix3d rot =
      (Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, 3).normalized())).toRotationMatrix();
  const Eigen::Vector3d mm(0.5, 0.75, 1.25);
  WriteNrrd(dir.File("f.nrrd"),
            "type: float\ndimension: 3\nsizes: 4 3 2\nencoding: gzip\nendian: big\n" +
                SpaceFields(rot, mm, /*lps=*/false),
            VoxelBytes(v, true), /*gzip=*/true);
  Result<Volume> r = LoadNrrd(dir.File("f.nrrd"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ExpectRampNormalised(*r);
  EXPECT_EQ(r->source_type, VoxelType::kF32);
  EXPECT_NEAR((r->spacing_m - mm * 1e-3).norm(), 0, 1e-12);
  EXPECT_NEAR((r->ras_from_index - rot).norm(), 0, 1e-12);
  EXPECT_TRUE(r->anatomical);
  // The same rotation written in LPS reads back as the same RAS matrix.
  WriteNrrd(dir.File("l.nrrd"),
            "type: float\ndimension: 3\nsizes: 4 3 2\nencoding: gz\nendian: big\n" +
                SpaceFields(rot, mm, /*lps=*/true),
            VoxelBytes(v, true), /*gzip=*/true);
  Result<Volume> l = LoadNrrd(dir.File("l.nrrd"));
  ASSERT_TRUE(l.ok()) << l.status().ToString();
  ExpectSameVolume(*l, *r);
  Result<NrrdHeader> hdr = ReadNrrdHeader(dir.File("l.nrrd"), 2048);
  ASSERT_TRUE(hdr.ok());
  EXPECT_NEAR((hdr->origin_m - Eigen::Vector3d(-1.5e-3, 2e-3, 3e-3)).norm(), 0, 1e-12);
}

TEST(Nrrd, DetachedHeaderWithByteSkipAndSpacings) {
  TempDir dir;
  std::vector<uint16_t> v(24);
  for (int i = 0; i < 24; ++i) v[i] = uint16_t(1000 + 7 * i);
  WritePlain(dir.File("d.raw"), Concat(std::vector<uint8_t>(7, 0xab), VoxelBytes(v, false)));
  WriteNhdr(dir.File("d.nhdr"),
            "type: unsigned short\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nendian: little\n"
            "spacings: 1.5 2 2.5\nbyte skip: 7\ndata file: d.raw\n");
  Result<Volume> r = LoadVolume(dir.File("d.nhdr"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ExpectRampNormalised(*r);
  EXPECT_EQ(r->source_type, VoxelType::kU16);
  EXPECT_FALSE(r->anatomical) << "spacings carry no orientation";
  EXPECT_NEAR((r->spacing_m - Eigen::Vector3d(1.5e-3, 2e-3, 2.5e-3)).norm(), 0, 1e-12);
  // byte skip -1: the voxels end the file, whatever precedes them; line skip.
  WritePlain(dir.File("e.raw"),
             Concat(std::vector<uint8_t>{'a', '\n', 'b', '\n', 'x', 'y'}, VoxelBytes(v, true)));
  WriteNhdr(dir.File("e.nhdr"),
            "type: uint16\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nendian: big\n"
            "byte skip: -1\ndata file: e.raw\n");
  WriteNhdr(dir.File("f.nhdr"),
            "type: uint16\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nendian: big\n"
            "line skip: 2\nbyte skip: 2\ndatafile: e.raw\n");
  for (const char* name : {"e.nhdr", "f.nhdr"}) {
    Result<Volume> e = LoadVolume(dir.File(name));
    ASSERT_TRUE(e.ok()) << e.status().ToString();
    EXPECT_EQ(e->voxels16, r->voxels16) << name;
  }
}

TEST(Nrrd, ReadsEveryScalarTypeAndItsAliases) {
  TempDir dir;
  auto write = [&](const std::string& type, const std::vector<uint8_t>& bytes) {
    WriteNrrd(dir.File("t.nrrd"),
              "type: " + type + "\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nendian: little\n",
              bytes);
    return LoadNrrd(dir.File("t.nrrd"));
  };
  std::vector<int8_t> i8(24);
  std::vector<uint8_t> u8(24);
  std::vector<int32_t> i32(24);
  std::vector<uint32_t> u32(24);
  std::vector<double> f64(24);
  for (int i = 0; i < 24; ++i) {
    i8[i] = int8_t(i - 12), u8[i] = uint8_t(3 * i), i32[i] = -100000 + 5000 * i;
    u32[i] = 3000000u + 1000u * uint32_t(i), f64[i] = 1e-3 * i;
  }
  const std::vector<std::pair<std::string, std::vector<uint8_t>>> cases = {
      {"signed char", VoxelBytes(i8, false)}, {"int8_t", VoxelBytes(i8, false)},
      {"uchar", VoxelBytes(u8, false)},       {"unsigned char", VoxelBytes(u8, false)},
      {"int", VoxelBytes(i32, false)},        {"int32", VoxelBytes(i32, false)},
      {"uint", VoxelBytes(u32, false)},       {"unsigned int", VoxelBytes(u32, false)},
      {"double", VoxelBytes(f64, false)},     {"short int", VoxelBytes(Ramp(), false)}};
  for (const auto& [type, bytes] : cases) {
    SCOPED_TRACE(type);
    Result<Volume> r = write(type, bytes);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectRampNormalised(*r);
    EXPECT_EQ(r->voxels16.empty(), type == "uchar" || type == "unsigned char");
  }
}

TEST(Nrrd, FourDimensionsWithASizeOneAxis) {
  TempDir dir;
  WriteNrrd(dir.File("v.nrrd"),
            "type: int16\ndimension: 4\nsizes: 1 4 3 2\nencoding: raw\nendian: little\n"
            "space: RAS\nspace directions: none (0,2,0) (3,0,0) (0,0,4)\n",
            VoxelBytes(Ramp(), false));
  Result<Volume> r = LoadNrrd(dir.File("v.nrrd"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->dims, (std::array<int, 3>{4, 3, 2}));
  ExpectRampNormalised(*r);
  EXPECT_EQ(r->ras_from_index.col(0), Eigen::Vector3d(0, 1, 0));
  EXPECT_NEAR((r->spacing_m - Eigen::Vector3d(2e-3, 3e-3, 4e-3)).norm(), 0, 1e-12);
}

TEST(Nrrd, Colin27AsNrrdEqualsTheNifti) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  Result<Volume> nii = LoadNifti(kDefaultVolumePath);
  ASSERT_TRUE(nii.ok()) << nii.status().ToString();
  TempDir dir;
  const std::string fields = "type: uint8\ndimension: 3\nsizes: 181 217 181\n" +
                             SpaceFields(nii->ras_from_index, nii->spacing_m * 1e3, /*lps=*/true);
  // The file's own u8 voxels, after its 352-byte header (vox_offset).
  const std::vector<uint8_t> raw = GunzipAll(kDefaultVolumePath);
  ASSERT_EQ(raw.size(), 352 + nii->voxel_count());
  const std::vector<uint8_t> voxels(raw.begin() + 352, raw.end());
  WriteNrrd(dir.File("ch2.nrrd"), fields + "encoding: gzip\n", voxels, /*gzip=*/true);
  WritePlain(dir.File("ch2.raw"), voxels);
  WriteNhdr(dir.File("ch2.nhdr"), fields + "encoding: raw\ndata file: ch2.raw\n");
  for (const char* name : {"ch2.nrrd", "ch2.nhdr"}) {
    SCOPED_TRACE(name);
    Result<Volume> r = LoadVolume(dir.File(name));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectSameVolume(*r, *nii);
  }
}

// Each bad file: one line, the expected code, naming the file and the field.
void ExpectRefused(const std::string& path, StatusCode code, const std::string& words) {
  SCOPED_TRACE(words);
  const std::string m = FailureOf(LoadNrrd(path), code);
  EXPECT_EQ(m.rfind(path, 0), 0u) << m;
  EXPECT_NE(m.find(words), std::string::npos) << m;
}

TEST(Nrrd, RejectsBadHeaders) {
  TempDir dir;
  const std::string f = dir.File("bad.nrrd");
  const std::vector<uint8_t> data = VoxelBytes(Ramp(), false);
  const std::string tail = "encoding: raw\nendian: little\n";
  std::ofstream(f) << "NRRD0009\ntype: short\n";
  ExpectRefused(f, StatusCode::kInvalidArgument, "not a NRRD file (magic 'NRRD0009'");
  WriteNrrd(f, "type: short\ndimension: 3\n" + tail, data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "sizes: missing");
  WriteNrrd(f, kRampFields + "encoding: bzip2\n", data);
  ExpectRefused(f, StatusCode::kUnimplemented, "encoding: 'bzip2' is not supported");
  WriteNrrd(f, "type: short\ndimension: 2\nsizes: 4 6\n" + tail, data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "dimension: 2 is not a 3D volume");
  WriteNrrd(f, "type: short\ndimension: 4\nsizes: 3 4 3 2\n" + tail, data);
  ExpectRefused(f, StatusCode::kUnimplemented, "sizes: '3 4 3 2'");
  WriteNrrd(f, "type: block\n" + kRampFields.substr(12) + tail, data);
  ExpectRefused(f, StatusCode::kUnimplemented, "type: 'block'");
  WriteNrrd(f, kRampFields + "encoding: raw\n", data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "endian: missing (needed for int16)");
  WriteNrrd(f, kRampFields + tail + "space: RAS\nspace directions: (1,0,0) (0,0,0) (0,0,1)\n",
            data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "space directions: axis 1: (0,0,0) has zero");
  WriteNrrd(f, kRampFields + tail + "space: RAS\nspace directions: (1,0,0) (2,0,0) (0,0,1)\n",
            data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "linearly dependent");
  WriteNrrd(f, kRampFields + tail + "space: RAS\nspace directions: (1,0) (0,1,0) (0,0,1)\n", data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "space directions: axis 0: '(1,0)'");
  WriteNrrd(f, kRampFields + tail + "space: right-anterior-superior-time\n", data);
  ExpectRefused(f, StatusCode::kUnimplemented, "space: 'right-anterior-superior-time'");
  WriteNrrd(f, kRampFields + tail + "data file: LIST\n", data);
  ExpectRefused(f, StatusCode::kUnimplemented, "data file: the LIST form");
  WriteNrrd(f, kRampFields + "encoding: gzip\nendian: little\n", data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "encoding: gzip, but the data");
  WriteNrrd(f, kRampFields + tail + "this line has no colon\n", data);
  ExpectRefused(f, StatusCode::kInvalidArgument, "line 8: 'this line has no colon'");
}

TEST(Nrrd, RejectsSizesBeforeAllocating) {
  TempDir dir;
  const std::string f = dir.File("big.nrrd");
  WriteNrrd(f, "type: short\ndimension: 3\nsizes: 100000 4 4\nencoding: raw\nendian: big\n",
            VoxelBytes(Ramp(), false));
  ExpectRefused(f, StatusCode::kInvalidArgument,
                "sizes[0]: 100000 exceeds the 3D image limit 2048");
  WriteNrrd(f, "type: short\ndimension: 3\nsizes: 4 -3 4\nencoding: raw\nendian: big\n", {});
  ExpectRefused(f, StatusCode::kInvalidArgument, "sizes[1]: '-3' is not a voxel count");
  // 10^12 voxels under a limit that lets each size through: the data file decides.
  WriteNrrd(f, "type: short\ndimension: 3\nsizes: 10000 10000 10000\nencoding: raw\nendian: big\n",
            VoxelBytes(Ramp(), false));
  Result<NrrdHeader> h = ReadNrrdHeader(f, 1 << 20);
  ASSERT_FALSE(h.ok());
  EXPECT_EQ(h.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(h.status().message().find("needs 2000000000"), std::string::npos)
      << h.status().message();
  // Gzip that cannot inflate to its sizes.
  WriteNrrd(f, "type: short\ndimension: 3\nsizes: 2000 2000 2000\nencoding: gzip\nendian: big\n",
            VoxelBytes(Ramp(), false), /*gzip=*/true);
  ExpectRefused(f, StatusCode::kDataLoss, "cannot inflate to 16000000000");
}

TEST(Nrrd, ShortDetachedDataNamesTheFileAndItsBytes) {
  TempDir dir;
  WritePlain(dir.File("s.raw"), std::vector<uint8_t>(40, 0));
  WriteNhdr(dir.File("s.nhdr"), kRampFields + "encoding: raw\nendian: little\ndata file: s.raw\n");
  const std::string m = FailureOf(LoadNrrd(dir.File("s.nhdr")), StatusCode::kDataLoss);
  EXPECT_EQ(
      m, dir.File("s.raw") + ": has 40 bytes, needs 48 (offset 0 + 48 voxel bytes, 4x3x2 int16)");
  WriteNhdr(dir.File("m.nhdr"), kRampFields + "encoding: raw\nendian: little\ndata file: no.raw\n");
  EXPECT_EQ(FailureOf(LoadNrrd(dir.File("m.nhdr")), StatusCode::kNotFound),
            dir.File("no.raw") + ": cannot open: No such file or directory");
  // A short gzip stream: the bytes it had.
  WriteNrrd(dir.File("g.nrrd"), kRampFields + "encoding: gzip\nendian: little\n",
            std::vector<uint8_t>(40, 0), /*gzip=*/true);
  const std::string g = FailureOf(LoadNrrd(dir.File("g.nrrd")), StatusCode::kDataLoss);
  EXPECT_EQ(g, dir.File("g.nrrd") + ": truncated: expected 48 voxel bytes, got 40 (8 missing)");
}

}  // namespace
}  // namespace cvbar
