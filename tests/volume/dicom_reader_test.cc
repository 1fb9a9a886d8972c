// DICOM loading (client/volume/dicom_reader.cc, dicom_series.cc): series
// written here with GDCM's writer from a CT phantom of known Hounsfield
// regions (tests/volume/dicom_files.h), checked voxel by voxel, in LPS
// mapped to RAS, compressed, and every refused kind of series.
#include "client/volume/dicom_reader.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "tests/temp_dir.h"
#include "tests/volume/dicom_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/dicom_files.h
namespace fs = std::filesystem;

// The data value voxel (i, j, k) of a 16-bit volume stands for.
double ValueAt(const Volume& v, int i, int j, int k) {
  const size_t idx = size_t(i) + size_t(v.dims[0]) * (size_t(j) + size_t(v.dims[1]) * k);
  return v.window_low + v.voxels16[idx] * (v.window_high - v.window_low) / 65535.0;
}

// Every voxel against the phantom, to the 16-bit quantum.
void ExpectPhantom(const Volume& v, const SeriesSpec& s) {
  ASSERT_EQ(v.dims, (std::array<int, 3>{s.cols, s.rows, s.slices}));
  ASSERT_EQ(v.voxels16.size(), v.voxel_count());
  const double quantum = (v.window_high - v.window_low) / 65535.0;
  int bad = 0;
  for (int k = 0; k < s.slices; ++k)
    for (int j = 0; j < s.rows; ++j)
      for (int i = 0; i < s.cols; ++i) {
        double want = s.hu ? s.hu(i, j, k) : PhantomHu(i, j, k, s.cols, s.rows);
        if (std::abs(ValueAt(v, i, j, k) - want) > quantum + s.slope / 2 && bad++ < 5) {
          ADD_FAILURE() << "voxel " << i << "," << j << "," << k << ": " << ValueAt(v, i, j, k)
                        << " HU, want " << want;
        }
      }
  EXPECT_EQ(bad, 0);
}

DicomLoadOptions Choose(const std::string& series) {
  DicomLoadOptions o;
  o.series = series;
  return o;
}

std::string Error(const Result<Volume>& v) { return v.ok() ? "ok" : v.status().message(); }

TEST(Dicom, AxialCtSeriesInHounsfieldUnits) {
  TempDir dir;
  SeriesSpec s;
  ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
  Result<Volume> v = LoadVolume(dir.path());  // a folder goes to LoadDicom
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  ExpectPhantom(*v, s);
  EXPECT_DOUBLE_EQ(v->window_low, -1000);
  EXPECT_DOUBLE_EQ(v->window_high, 1200);
  EXPECT_EQ(v->source_type, VoxelType::kI16);
  EXPECT_NEAR(v->spacing_m.x(), 0.0008, 1e-9);  // Pixel Spacing[1]: between columns
  EXPECT_NEAR(v->spacing_m.y(), 0.0006, 1e-9);
  EXPECT_NEAR(v->spacing_m.z(), 0.0025, 1e-9);
  EXPECT_NEAR(v->extent_m().x(), 24 * 0.0008, 1e-9);
  EXPECT_NEAR(v->extent_m().z(), 10 * 0.0025, 1e-9);
  // LPS -> RAS: i runs to the patient's left (RAS -x), j posterior (-y).
  EXPECT_TRUE(v->anatomical);
  Eigen::Matrix3d want;
  want << -1, 0, 0, 0, -1, 0, 0, 0, 1;
  EXPECT_TRUE(v->ras_from_index.isApprox(want, 1e-9)) << v->ras_from_index;
  ASSERT_TRUE(v->suggested_window.has_value());
  EXPECT_NEAR((*v->suggested_window)[0], -160, 1e-6);
  EXPECT_NEAR((*v->suggested_window)[1], 240, 1e-6);
}

TEST(Dicom, SlicesSortedAlongTheNormalNotByName) {
  // Feet-first: positions descend in z, so the normal ordering differs
  // from both the file names (shuffled) and the instance numbers.
  TempDir dir;
  SeriesSpec s;
  s.row_dir = {-1, 0, 0};  // normal row x col = (0, 0, -1)
  s.hu = [](int i, int j, int k) { return k * 100.0 - 500 + i; };
  ASSERT_FALSE(WriteSeries(dir.path(), s, 99).empty());
  Result<Volume> v = LoadDicom(dir.path());
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  ExpectPhantom(*v, s);
  EXPECT_TRUE(v->ras_from_index.col(2).isApprox(Eigen::Vector3d(0, 0, -1), 1e-9));
  EXPECT_TRUE(v->ras_from_index.col(0).isApprox(Eigen::Vector3d(1, 0, 0), 1e-9));
}

TEST(Dicom, SignedPixelsAndSlope) {
  TempDir dir;
  SeriesSpec s;
  s.is_signed = true;
  s.slope = 2;
  s.intercept = 0;
  ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
  Result<Volume> v = LoadDicom(dir.path());
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  ExpectPhantom(*v, s);
}

TEST(Dicom, ObliqueOrientation) {
  TempDir dir;
  SeriesSpec s;
  const double a = 0.3;  // rotated about the LPS z axis, then tipped about x
  Eigen::Matrix3d rz, rx;
  rz << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  rx << 1, 0, 0, 0, std::cos(0.2), -std::sin(0.2), 0, std::sin(0.2), std::cos(0.2);
  s.row_dir = rx * rz * Eigen::Vector3d::UnitX();
  s.col_dir = rx * rz * Eigen::Vector3d::UnitY();
  ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
  Result<Volume> v = LoadDicom(dir.path());
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  ExpectPhantom(*v, s);
  const Eigen::Matrix3d flip = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  EXPECT_TRUE(v->ras_from_index.col(0).isApprox(flip * s.row_dir, 1e-5));
  EXPECT_TRUE(v->ras_from_index.col(1).isApprox(flip * s.col_dir, 1e-5));
  EXPECT_TRUE(v->ras_from_index.col(2).isApprox(flip * s.row_dir.cross(s.col_dir), 1e-5));
  EXPECT_NEAR(v->spacing_m.z(), 0.0025, 1e-8);
}

TEST(Dicom, TwoSeriesListedAndChosenByUidOrIndex) {
  TempDir dir;
  SeriesSpec a, b;
  a.description = "bone";
  b.description = "small";
  b.cols = 16;
  b.rows = 12;
  b.slices = 5;
  b.name_prefix = "g";
  const std::string uid_a = WriteSeries(dir.path(), a), uid_b = WriteSeries(dir.path(), b);
  ASSERT_FALSE(uid_a.empty());
  ASSERT_FALSE(uid_b.empty());
  Result<std::vector<DicomSeriesInfo>> list = ListDicomSeries(dir.path());
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->size(), 2u);
  const int ia = (*list)[0].uid == uid_a ? 0 : 1;
  const DicomSeriesInfo& info = (*list)[ia];
  EXPECT_EQ(info.uid, uid_a);
  EXPECT_EQ(info.modality, "CT");
  EXPECT_EQ(info.patient, "Phantom^Test");
  EXPECT_EQ(info.study, "phantom study");
  EXPECT_EQ(info.description, "bone");
  EXPECT_EQ(info.size, (std::array<int, 3>{24, 20, 10}));
  EXPECT_EQ(info.files, 10);
  EXPECT_NEAR(info.spacing_m.z(), 0.0025, 1e-9);
  EXPECT_NE(DicomSeriesLine(ia, info).find("24x20x10"), std::string::npos);

  Result<Volume> none = LoadDicom(dir.path());
  ASSERT_FALSE(none.ok());
  EXPECT_NE(Error(none).find("2 series"), std::string::npos) << Error(none);
  EXPECT_NE(Error(none).find(uid_b), std::string::npos) << Error(none);
  EXPECT_EQ(Error(none).find('\n'), std::string::npos);

  Result<Volume> by_uid = LoadDicom(dir.path(), Choose(uid_b));
  ASSERT_TRUE(by_uid.ok()) << by_uid.status().ToString();
  ExpectPhantom(*by_uid, b);
  Result<Volume> by_index = LoadDicom(dir.path(), Choose(std::to_string(ia)));
  ASSERT_TRUE(by_index.ok()) << by_index.status().ToString();
  ExpectPhantom(*by_index, a);
  EXPECT_NE(Error(LoadDicom(dir.path(), Choose("7"))).find("no such series"), std::string::npos);
}

TEST(Dicom, CompressedTransferSyntaxesDecodeToTheSameValues) {
  TempDir plain, packed;
  SeriesSpec s;
  s.slices = 4;
  ASSERT_FALSE(WriteSeries(plain.path(), s).empty());
  const std::pair<const char*, gdcm::TransferSyntax::TSType> syntaxes[] = {
      {"jpeg-lossless", gdcm::TransferSyntax::JPEGLosslessProcess14_1},
      {"jpeg-ls", gdcm::TransferSyntax::JPEGLSLossless},
      {"jpeg2000", gdcm::TransferSyntax::JPEG2000Lossless},
      {"rle", gdcm::TransferSyntax::RLELossless},
      {"big-endian", gdcm::TransferSyntax::ExplicitVRBigEndian}};
  for (const auto& [name, ts] : syntaxes) {
    SCOPED_TRACE(name);
    const std::string out = packed.File(name);
    fs::create_directory(out);
    for (const auto& e : fs::directory_iterator(plain.path())) {
      ASSERT_TRUE(Transcode(e.path(), out + "/" + e.path().filename().string(), ts));
    }
    Result<Volume> v = LoadDicom(out);
    ASSERT_TRUE(v.ok()) << v.status().ToString();
    ExpectPhantom(*v, s);
  }
}

// The one line of a refused load: names `file`, no newline.
void ExpectRefused(const Result<Volume>& v, const std::string& file, const std::string& what) {
  ASSERT_FALSE(v.ok()) << "loaded, want: " << what;
  EXPECT_NE(Error(v).find(file), std::string::npos) << Error(v);
  EXPECT_NE(Error(v).find(what), std::string::npos) << Error(v);
  EXPECT_EQ(Error(v).find('\n'), std::string::npos) << Error(v);
}

// The file of slice k ("f<perm[k]>.dcm"), found by its position.
std::string FileOfSlice(const std::string& dir, const SeriesSpec& s, int k, uint32_t seed = 7) {
  std::vector<int> perm(s.slices);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(seed));
  char name[64];
  std::snprintf(name, sizeof name, "%s%03d.dcm", s.name_prefix.c_str(), perm[k]);
  return dir + "/" + name;
}

TEST(Dicom, IrregularSeriesRefusedNamingTheSlice) {
  {
    TempDir dir;
    SeriesSpec s;
    s.size = [](int k) { return k == 6 ? std::array<int, 2>{20, 20} : std::array<int, 2>{24, 20}; };
    ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
    ExpectRefused(LoadDicom(dir.path()), FileOfSlice(dir.path(), s, 6), "20x20 pixels");
  }
  {
    TempDir dir;
    SeriesSpec s;  // slice 5 missing: a 2x step before slice 6
    s.position = [&s](int k) -> Eigen::Vector3d {
      return s.origin_mm + Eigen::Vector3d(0, 0, (k < 5 ? k : k + 1) * 2.5);
    };
    ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
    ExpectRefused(LoadDicom(dir.path()), FileOfSlice(dir.path(), s, 5), "missing slice");
  }
  {
    TempDir dir;
    SeriesSpec s;
    s.position = [&s](int k) -> Eigen::Vector3d {
      return s.origin_mm + Eigen::Vector3d(0, 0, k * 2.5 + (k == 4 ? 0.4 : 0));
    };
    ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
    ExpectRefused(LoadDicom(dir.path()), FileOfSlice(dir.path(), s, 4), "uneven slice spacing");
  }
  {
    TempDir dir;
    SeriesSpec s;  // gantry tilt: steps lean along y
    s.position = [&s](int k) -> Eigen::Vector3d {
      return s.origin_mm + Eigen::Vector3d(0, k * 0.5, k * 2.5);
    };
    ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
    ExpectRefused(LoadDicom(dir.path()), FileOfSlice(dir.path(), s, 1), "gantry tilt");
  }
  {
    TempDir dir;
    SeriesSpec s;
    s.slices = 1;
    ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
    ExpectRefused(LoadDicom(dir.path()), FileOfSlice(dir.path(), s, 0), "one slice");
  }
}

TEST(Dicom, FolderWithoutImagesRefused) {
  TempDir dir;
  std::ofstream(dir.File("notes.txt")) << "not DICOM\n";
  ExpectRefused(LoadDicom(dir.path()), dir.path(), "no DICOM image series");
  EXPECT_FALSE(ListDicomSeries(dir.path()).ok());
  EXPECT_EQ(LoadDicom(dir.File("absent")).status().code(), StatusCode::kNotFound);
}

TEST(Dicom, TruncatedFileRefusedBeforeReading) {
  TempDir dir;
  SeriesSpec s;
  s.slices = 3;
  ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
  const std::string victim = FileOfSlice(dir.path(), s, 1);
  fs::resize_file(victim, fs::file_size(victim) - 600);
  ExpectRefused(LoadDicom(dir.path()), victim, "truncated");
}

TEST(Dicom, CorruptCompressedFrameRefused) {
  TempDir plain, packed;
  SeriesSpec s;
  s.slices = 3;
  ASSERT_FALSE(WriteSeries(plain.path(), s).empty());
  for (const auto& e : fs::directory_iterator(plain.path())) {
    ASSERT_TRUE(Transcode(e.path(), packed.File(e.path().filename()),
                          gdcm::TransferSyntax::JPEGLosslessProcess14_1));
  }
  // Overwrite the JPEG stream (from its SOI marker FF D8) of one slice.
  const std::string victim = FileOfSlice(packed.path(), s, 2);
  std::fstream f(victim, std::ios::in | std::ios::out | std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(f)), {});
  const size_t soi = bytes.find("\xFF\xD8\xFF");
  ASSERT_NE(soi, std::string::npos);
  f.seekp(soi);
  const std::string junk(std::min<size_t>(200, bytes.size() - soi - 20), '\x5a');
  f.write(junk.data(), junk.size());
  f.close();
  ExpectRefused(LoadDicom(packed.path()), victim, "decode");
}

TEST(Dicom, PreambleAndDicomdirDispatch) {
  TempDir dir;
  SeriesSpec s;
  s.slices = 2;
  ASSERT_FALSE(WriteSeries(dir.path(), s).empty());
  EXPECT_TRUE(IsDicomPath(dir.path()));
  EXPECT_TRUE(IsDicomPath(FileOfSlice(dir.path(), s, 0)));
  EXPECT_TRUE(IsDicomPath(dir.File("DICOMDIR")));
  std::ofstream(dir.File("x.nii")) << std::string(400, 'x');
  EXPECT_FALSE(IsDicomPath(dir.File("x.nii")));
  // One single-frame file: a series of one slice.
  ExpectRefused(LoadVolume(FileOfSlice(dir.path(), s, 0)), FileOfSlice(dir.path(), s, 0),
                "one slice");
}

}  // namespace
}  // namespace cvbar
