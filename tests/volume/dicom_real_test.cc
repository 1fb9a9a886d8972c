// DICOM files made by other tools (client/volume/dicom_reader.h): the small
// real test files Debian ships in python3-pydicom (scripts/setup installs
// it, so a missing file fails the test): CT_small.dcm, MR_small.dcm in
// several transfer syntaxes, and the DICOMDIR tree.
//
// Each is one slice, and LoadDicom refuses a one-slice series by design, so
// the headers are checked through ListDicomSeries and the file itself, and
// the decoding through a two-slice series made here from it: the file
// copied as it is (its transfer syntax and pixel bytes untouched, GDCM's
// plain gdcm::Reader/Writer, no image re-encoding) plus a copy moved one
// slice thickness along the normal with its own SOP Instance UID.
#include <gdcmAttribute.h>
#include <gdcmReader.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "client/volume/dicom_reader.h"
#include "client/volume/volume.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
namespace fs = std::filesystem;

// Where Debian's python3-pydicom puts pydicom/data/test_files.
const std::string kTestFiles = "/usr/lib/python3/dist-packages/pydicom/data/test_files/";

// The path of a pydicom test file; fails the test when it is missing.
std::string Need(const std::string& name) {
  const std::string path = kTestFiles + name;
  EXPECT_TRUE(fs::exists(path)) << path << " missing: install python3-pydicom (scripts/setup)";
  return path;
}

// Writes `file` twice into `dir` as a two-slice series (see the header
// comment): slice 1 is moved by `step_mm` along the slice normal. False
// when GDCM cannot read or write it.
bool TwoSliceSeries(const std::string& file, const std::string& dir, double step_mm) {
  for (int k = 0; k < 2; ++k) {
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    if (!r.Read()) return false;
    gdcm::DataSet& ds = r.GetFile().GetDataSet();
    gdcm::Attribute<0x0020, 0x0032> position;  // Image Position (Patient)
    gdcm::Attribute<0x0020, 0x0037> orientation;
    position.SetFromDataSet(ds);
    orientation.SetFromDataSet(ds);
    const double* o = orientation.GetValues();
    const double n[3] = {o[1] * o[5] - o[2] * o[4], o[2] * o[3] - o[0] * o[5],
                         o[0] * o[4] - o[1] * o[3]};
    for (int a = 0; a < 3; ++a) position.SetValue(position.GetValue(a) + k * step_mm * n[a], a);
    ds.Replace(position.GetAsDataElement());
    if (k == 1) {
      gdcm::UIDGenerator gen;
      gdcm::Attribute<0x0008, 0x0018> sop = {gen.Generate()};
      ds.Replace(sop.GetAsDataElement());
    }
    gdcm::Writer w;
    w.SetFile(r.GetFile());
    w.SetFileName((dir + "/slice" + std::to_string(k) + ".dcm").c_str());
    if (!w.Write()) return false;
  }
  return true;
}

Result<Volume> LoadTwoSlices(const std::string& file, const TempDir& dir, double step_mm) {
  if (!TwoSliceSeries(file, dir.path(), step_mm)) return Internal(file + ": GDCM cannot copy it");
  return LoadDicom(dir.path());
}

std::string Error(const Result<Volume>& v) { return v.ok() ? "ok" : v.status().message(); }

TEST(DicomReal, CtSmallHeaderThroughTheListing) {
  const std::string file = Need("CT_small.dcm");
  Result<std::vector<DicomSeriesInfo>> series = ListDicomSeries(file);
  ASSERT_TRUE(series.ok()) << series.status().message();
  ASSERT_EQ(series->size(), 1u);
  const DicomSeriesInfo& s = (*series)[0];
  EXPECT_EQ(s.uid, "1.3.6.1.4.1.5962.1.3.1.1.20040119072730.12322");
  EXPECT_EQ(s.modality, "CT");
  EXPECT_EQ(s.patient, "CompressedSamples^CT1");
  EXPECT_EQ(s.size, (std::array<int, 3>{128, 128, 1}));
  EXPECT_NEAR(s.spacing_m.x(), 0.661468e-3, 1e-9);
  EXPECT_NEAR(s.spacing_m.y(), 0.661468e-3, 1e-9);
  EXPECT_EQ(s.files, 1);
  // One slice: refused, by design, naming the file or its series.
  Result<Volume> one = LoadDicom(file);
  EXPECT_FALSE(one.ok());
  EXPECT_EQ(one.status().code(), StatusCode::kInvalidArgument) << Error(one);
}

// Stored values 128..2191 with Rescale Intercept -1024: -896..1167 HU.
TEST(DicomReal, CtSmallDecodesToHounsfieldUnits) {
  TempDir dir;
  Result<Volume> v = LoadTwoSlices(Need("CT_small.dcm"), dir, 5.0);
  ASSERT_TRUE(v.ok()) << Error(v);
  EXPECT_EQ(v->dims, (std::array<int, 3>{128, 128, 2}));
  EXPECT_NEAR(v->spacing_m.x(), 0.661468e-3, 1e-9);
  EXPECT_NEAR(v->spacing_m.y(), 0.661468e-3, 1e-9);
  EXPECT_NEAR(v->spacing_m.z(), 5e-3, 1e-9);
  EXPECT_EQ(v->source_type, VoxelType::kI16);
  EXPECT_DOUBLE_EQ(v->window_low, -896);
  EXPECT_DOUBLE_EQ(v->window_high, 1167);
  ASSERT_EQ(v->voxels16.size(), v->voxel_count());
  // Both slices hold the same pixels.
  const size_t slice = size_t(128) * 128;
  EXPECT_TRUE(
      std::equal(v->voxels16.begin(), v->voxels16.begin() + slice, v->voxels16.begin() + slice));
  // LPS -> RAS: rows along -x (the patient's right), columns along -y.
  EXPECT_NEAR(v->ras_from_index(0, 0), -1, 1e-9);
  EXPECT_NEAR(v->ras_from_index(1, 1), -1, 1e-9);
  EXPECT_NEAR(v->ras_from_index(2, 2), 1, 1e-9);
}

// MR_small.dcm (explicit little endian, values 127..2145, Window Center 600
// and Width 1600) and its re-encodings: each present variant decodes to the
// very same 16-bit voxels.
TEST(DicomReal, MrSmallTransferSyntaxesDecodeToTheSameVoxels) {
  TempDir ref_dir;
  Result<Volume> ref = LoadTwoSlices(Need("MR_small.dcm"), ref_dir, 0.8);
  ASSERT_TRUE(ref.ok()) << Error(ref);
  EXPECT_EQ(ref->dims, (std::array<int, 3>{64, 64, 2}));
  ASSERT_EQ(ref->voxels16.size(), ref->voxel_count());
  EXPECT_NEAR(ref->spacing_m.x(), 0.3125e-3, 1e-9);
  EXPECT_NEAR(ref->spacing_m.z(), 0.8e-3, 1e-9);
  EXPECT_DOUBLE_EQ(ref->window_low, 127);
  EXPECT_DOUBLE_EQ(ref->window_high, 2145);
  ASSERT_TRUE(ref->suggested_window.has_value());
  EXPECT_DOUBLE_EQ((*ref->suggested_window)[0], -200);
  EXPECT_DOUBLE_EQ((*ref->suggested_window)[1], 1400);
  Result<std::vector<DicomSeriesInfo>> listed = ListDicomSeries(Need("MR_small.dcm"));
  ASSERT_TRUE(listed.ok()) << listed.status().message();
  ASSERT_EQ(listed->size(), 1u);
  EXPECT_EQ((*listed)[0].modality, "MR");
  EXPECT_EQ((*listed)[0].size, (std::array<int, 3>{64, 64, 1}));

  int compared = 0;
  for (const char* name :
       {"MR_small_implicit.dcm", "MR_small_bigendian.dcm", "MR_small_expb.dcm", "MR_small_RLE.dcm",
        "MR_small_jp2klossless.dcm", "MR_small_jpeg_ls_lossless.dcm", "MR_small_padded.dcm"}) {
    // Debian's package holds every one of these; a newer pydicom may drop
    // one, so only the present ones are compared (and at least four).
    if (!fs::exists(kTestFiles + name)) continue;
    SCOPED_TRACE(name);
    TempDir dir;
    Result<Volume> v = LoadTwoSlices(kTestFiles + name, dir, 0.8);
    ASSERT_TRUE(v.ok()) << Error(v);
    EXPECT_EQ(v->dims, ref->dims);
    EXPECT_DOUBLE_EQ(v->window_low, ref->window_low);
    EXPECT_DOUBLE_EQ(v->window_high, ref->window_high);
    EXPECT_TRUE(v->voxels16 == ref->voxels16);
    ++compared;
  }
  EXPECT_GE(compared, 4);
}

// The DICOMDIR tree (3 patients; 13 series records: CR, CT, MR): listing
// the DICOMDIR scans its folder and finds every series its records name,
// with the record's modality; 98892001/CT5N holds 5 slices of 16x16.
//
// Listed from a copy of the tree without DICOMDIR-nooffset: gdcm::Scanner
// aborts on that file (Debian's GDCM keeps its assertions:
// gdcmFileMetaInformation.cxx ReadCompat "is.good()"), so scanning the
// tree as shipped kills the process -- a known problem of ScanDicom, not
// of this test, reported with issue 21.
TEST(DicomReal, DicomdirTreeListsItsSeries) {
  const std::string tree = Need("dicomdirtests/DICOMDIR");
  ASSERT_TRUE(fs::exists(kTestFiles + "dicomdirtests/DICOMDIR-nooffset"));
  TempDir copy;
  const fs::path from = fs::path(tree).parent_path();
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(from)) {
    if (!e.is_regular_file() || e.path().filename() == "DICOMDIR-nooffset") continue;
    const fs::path to = fs::path(copy.path()) / fs::relative(e.path(), from);
    fs::create_directories(to.parent_path());
    fs::copy_file(e.path(), to);
  }
  Result<std::vector<DicomSeriesInfo>> series = ListDicomSeries(copy.path() + "/DICOMDIR");
  ASSERT_TRUE(series.ok()) << series.status().message();
  const std::string p = "1.3.6.1.4.1.5962.1.1.0.0.0.";
  const std::vector<std::pair<std::string, std::string>> records = {
      {"1196527414.5534.0.10", "CR"},   {"1196527414.5534.0.6", "CR"},
      {"1196527414.5534.0.8", "CR"},    {"1196530851.28319.0.2", "CT"},
      {"1194734704.16302.0.2", "CT"},   {"1194734704.16302.0.6", "CT"},
      {"1196533885.18148.0.475", "MR"}, {"1196533885.18148.0.481", "MR"},
      {"1196533885.18148.0.134", "MR"}, {"1196533885.18148.0.136", "MR"},
      {"1196533885.18148.0.15", "MR"},  {"1196533885.18148.0.17", "MR"},
      {"1196533885.18148.0.118", "MR"}};
  for (const auto& [tail, modality] : records) {
    auto it = std::find_if(series->begin(), series->end(),
                           [&](const DicomSeriesInfo& s) { return s.uid == p + tail; });
    ASSERT_NE(it, series->end()) << p + tail << " not listed";
    EXPECT_EQ(it->modality, modality) << it->uid;
  }
  auto ct5 = std::find_if(series->begin(), series->end(), [&](const DicomSeriesInfo& s) {
    return s.uid == p + "1194734704.16302.0.6";
  });
  ASSERT_NE(ct5, series->end());
  EXPECT_EQ(ct5->files, 5);
  EXPECT_EQ(ct5->size, (std::array<int, 3>{16, 16, 5}));
  // The listing line carries the series' facts.
  const std::string line = DicomSeriesLine(0, *ct5);
  EXPECT_NE(line.find(ct5->uid), std::string::npos) << line;
  EXPECT_NE(line.find("CT"), std::string::npos) << line;
  EXPECT_NE(line.find("16x16x5"), std::string::npos) << line;
}

}  // namespace
}  // namespace cvbar
