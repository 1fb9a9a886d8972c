// DICOM series written with GDCM's writer for the DICOM reader tests
// (tests/volume/dicom_reader_test.cc): a synthetic CT phantom with known
// Hounsfield regions, one file per slice under shuffled names, any
// orientation and slice positions, re-encoded in another transfer syntax.
#pragma once

#include <gdcmAttribute.h>
#include <gdcmImage.h>
#include <gdcmImageChangeTransferSyntax.h>
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmTrace.h>
#include <gdcmUIDGenerator.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace cvbar::volumetest {

// The phantom, in Hounsfield units at voxel (i, j, k): air -1000 around a
// water cylinder (0) along k, and a bone rod (1200) inside it towards
// high i (the patient's left for an axial series) and low j.
inline double PhantomHu(int i, int j, int k, int cols, int rows) {
  const double x = i - (cols - 1) / 2.0, y = j - (rows - 1) / 2.0;
  const double r = std::min(cols, rows) * 0.4;
  if (std::hypot(x - r * 0.5, y + r * 0.3) < r * 0.25) return 1200;
  if (std::hypot(x, y) < r) return 0;
  return -1000 + 0 * k;
}

struct SeriesSpec {
  int cols = 24, rows = 20, slices = 10;
  double col_spacing_mm = 0.8, row_spacing_mm = 0.6, step_mm = 2.5;
  Eigen::Vector3d row_dir{1, 0, 0}, col_dir{0, 1, 0};  // LPS, Image Orientation
  Eigen::Vector3d origin_mm{-10, -20, 30};             // first slice's position
  // Stored = (HU - intercept) / slope; unsigned storage needs intercept <= -1000.
  double slope = 1, intercept = -1024;
  bool is_signed = false;
  double window_center = 40, window_width = 400;
  std::string series_uid;  // generated when empty
  std::string description = "phantom";
  std::string name_prefix = "f";
  // Slice k's position (default: origin + k * step * normal) and size.
  std::function<Eigen::Vector3d(int)> position;
  std::function<std::array<int, 2>(int)> size;  // {cols, rows}
  std::function<double(int, int, int)> hu;      // default PhantomHu
};

// Writes one slice; false when GDCM fails.
inline bool WriteSlice(const std::string& file, const SeriesSpec& s, int k, const std::string& uid,
                       const std::string& study_uid) {
  const std::array<int, 2> size = s.size ? s.size(k) : std::array<int, 2>{s.cols, s.rows};
  const Eigen::Vector3d n = s.row_dir.cross(s.col_dir);
  const Eigen::Vector3d p = s.position ? s.position(k) : s.origin_mm + k * s.step_mm * n;
  gdcm::ImageWriter w;
  gdcm::Image& im = w.GetImage();
  im.SetNumberOfDimensions(2);
  im.SetDimension(0, size[0]);
  im.SetDimension(1, size[1]);
  im.SetPixelFormat(s.is_signed ? gdcm::PixelFormat::INT16 : gdcm::PixelFormat::UINT16);
  im.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
  im.SetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
  im.SetSpacing(0, s.col_spacing_mm);
  im.SetSpacing(1, s.row_spacing_mm);
  im.SetSpacing(2, s.step_mm);
  // Per component: SetOrigin(const double[3]) keeps only as many values
  // as the image has dimensions (2 here).
  for (int a = 0; a < 3; ++a) im.SetOrigin(a, p[a]);
  const double dc[6] = {s.row_dir.x(), s.row_dir.y(), s.row_dir.z(),
                        s.col_dir.x(), s.col_dir.y(), s.col_dir.z()};
  im.SetDirectionCosines(dc);
  im.SetSlope(s.slope);
  im.SetIntercept(s.intercept);
  std::vector<uint16_t> px(size_t(size[0]) * size[1]);
  for (int j = 0; j < size[1]; ++j)
    for (int i = 0; i < size[0]; ++i) {
      double hu = s.hu ? s.hu(i, j, k) : PhantomHu(i, j, k, size[0], size[1]);
      long stored = std::lround((hu - s.intercept) / s.slope);
      px[i + size_t(size[0]) * j] =
          s.is_signed ? uint16_t(int16_t(stored)) : uint16_t(std::clamp(stored, 0L, 65535L));
    }
  gdcm::DataElement pixels(gdcm::Tag(0x7fe0, 0x0010));
  pixels.SetByteValue(reinterpret_cast<const char*>(px.data()), uint32_t(px.size() * 2));
  im.SetDataElement(pixels);
  gdcm::DataSet& ds = w.GetFile().GetDataSet();
  gdcm::UIDGenerator gen;
  auto put = [&](uint16_t g, uint16_t e, const std::string& v) {
    gdcm::DataElement de(gdcm::Tag(g, e));
    std::string padded = v.size() % 2 ? v + " " : v;
    de.SetByteValue(padded.data(), uint32_t(padded.size()));
    ds.Replace(de);
  };
  gdcm::Attribute<0x0008, 0x0016> sop_class = {"1.2.840.10008.5.1.4.1.1.2"};  // CT Image Storage
  ds.Replace(sop_class.GetAsDataElement());
  gdcm::Attribute<0x0008, 0x0060> modality = {"CT"};
  ds.Replace(modality.GetAsDataElement());
  gdcm::Attribute<0x0008, 0x0018> sop = {gen.Generate()};
  ds.Replace(sop.GetAsDataElement());
  put(0x0020, 0x000e, uid);
  put(0x0020, 0x000d, study_uid);
  put(0x0010, 0x0010, "Phantom^Test");
  put(0x0008, 0x1030, "phantom study");
  put(0x0008, 0x103e, s.description);
  put(0x0018, 0x0050, std::to_string(s.step_mm));
  put(0x0020, 0x0013, std::to_string(s.slices - k));  // instance numbers run backwards
  put(0x0028, 0x1050, std::to_string(s.window_center));
  put(0x0028, 0x1051, std::to_string(s.window_width));
  w.SetFileName(file.c_str());
  return w.Write();
}

// The series under dir, slice k in "<prefix><perm[k]>.dcm" (shuffled); its UID.
inline std::string WriteSeries(const std::string& dir, const SeriesSpec& s, uint32_t seed = 7) {
  gdcm::Trace::WarningOff();  // GDCM's notes on what it defaults
  gdcm::UIDGenerator gen;
  const std::string uid = s.series_uid.empty() ? gen.Generate() : s.series_uid;
  const std::string study = gen.Generate();
  std::vector<int> perm(s.slices);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(seed));
  for (int k = 0; k < s.slices; ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "%s%03d.dcm", s.name_prefix.c_str(), perm[k]);
    if (!WriteSlice(dir + "/" + name, s, k, uid, study)) return "";
  }
  return uid;
}

// Re-encodes `in` into `out` in transfer syntax `ts`; false when GDCM fails.
inline bool Transcode(const std::string& in, const std::string& out, gdcm::TransferSyntax ts) {
  gdcm::ImageReader r;
  r.SetFileName(in.c_str());
  if (!r.Read()) return false;
  gdcm::ImageChangeTransferSyntax change;
  change.SetTransferSyntax(ts);
  change.SetInput(r.GetImage());
  if (!change.Change()) return false;
  gdcm::ImageWriter w;
  w.SetFileName(out.c_str());
  w.SetFile(r.GetFile());
  w.SetImage(change.GetOutput());
  return w.Write();
}

}  // namespace cvbar::volumetest
