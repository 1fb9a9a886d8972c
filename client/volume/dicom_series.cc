// Finding DICOM series (dicom_series.h, ListDicomSeries in dicom_reader.h):
// the files under a path, their header tags through gdcm::Scanner (which
// stops before Pixel Data), grouped by Series Instance UID.
#include "client/volume/dicom_series.h"

#include <gdcmDirectory.h>
#include <gdcmScanner.h>
#include <gdcmTag.h>
#include <gdcmTrace.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>

#include "client/volume/dicom_reader.h"

namespace cvbar {
namespace volume_internal {
namespace {

namespace fs = std::filesystem;

const gdcm::Tag kSeriesUid(0x0020, 0x000e), kPatientName(0x0010, 0x0010),
    kStudyDescription(0x0008, 0x1030), kSeriesDescription(0x0008, 0x103e),
    kModality(0x0008, 0x0060), kRows(0x0028, 0x0010), kColumns(0x0028, 0x0011),
    kPixelSpacing(0x0028, 0x0030), kPosition(0x0020, 0x0032), kOrientation(0x0020, 0x0037),
    kFrames(0x0028, 0x0008), kBitsAllocated(0x0028, 0x0100), kSamplesPerPixel(0x0028, 0x0002),
    kWindowCenter(0x0028, 0x1050), kWindowWidth(0x0028, 0x1051);

// A scanner string without its DICOM padding (trailing spaces and NULs).
std::string Trimmed(const char* s) {
  if (!s) return "";
  std::string t(s);
  while (!t.empty() && (t.back() == ' ' || t.back() == '\0')) t.pop_back();
  while (!t.empty() && t.front() == ' ') t.erase(t.begin());
  return t;
}

// The numbers of a multi-valued decimal string ("0.7\0.7"); stops at the
// first part that is not a finite number.
std::vector<double> Numbers(const char* s) {
  std::vector<double> out;
  if (!s) return out;
  const char* p = s;
  while (*p) {
    char* end = nullptr;
    double x = std::strtod(p, &end);
    if (end == p || !std::isfinite(x)) break;
    out.push_back(x);
    p = end;
    while (*p == ' ') ++p;
    if (*p != '\\') break;
    ++p;
  }
  return out;
}

// An integer tag (IS or US as text); -1 when absent or not a number.
int Integer(const char* s) {
  std::vector<double> v = Numbers(s);
  if (v.empty() || v[0] < 0 || v[0] > 1e9 || v[0] != std::floor(v[0])) return -1;
  return static_cast<int>(v[0]);
}

DicomFileTags TagsOf(const gdcm::Scanner& scanner, const std::string& file) {
  auto get = [&](const gdcm::Tag& t) { return scanner.GetValue(file.c_str(), t); };
  DicomFileTags f;
  f.path = file;
  f.rows = Integer(get(kRows));
  f.columns = Integer(get(kColumns));
  f.frames = get(kFrames) ? Integer(get(kFrames)) : 1;  // <= 0: refused on load
  f.bits_allocated = Integer(get(kBitsAllocated));
  int samples = Integer(get(kSamplesPerPixel));
  f.samples_per_pixel = samples > 0 ? samples : 1;
  std::vector<double> pos = Numbers(get(kPosition));
  if (pos.size() == 3) {
    f.has_position = true;
    f.position_mm = {pos[0], pos[1], pos[2]};
  }
  std::vector<double> iop = Numbers(get(kOrientation));
  if (iop.size() == 6) {
    Eigen::Vector3d r(iop[0], iop[1], iop[2]), c(iop[3], iop[4], iop[5]);
    if (r.norm() > 0.5 && c.norm() > 0.5 && std::abs(r.normalized().dot(c.normalized())) < 1e-3) {
      f.has_orientation = true;
      f.row_dir = r.normalized();
      f.col_dir = c.normalized();
    }
  }
  std::vector<double> ps = Numbers(get(kPixelSpacing));
  if (ps.size() == 2 && ps[0] > 0 && ps[1] > 0) {
    f.has_pixel_spacing = true;
    f.pixel_spacing_mm = {ps[0], ps[1]};
  }
  f.patient = Trimmed(get(kPatientName));
  f.study = Trimmed(get(kStudyDescription));
  f.description = Trimmed(get(kSeriesDescription));
  f.modality = Trimmed(get(kModality));
  std::vector<double> wc = Numbers(get(kWindowCenter)), ww = Numbers(get(kWindowWidth));
  if (!wc.empty() && !ww.empty() && ww[0] > 0) {
    f.has_window = true;
    f.window_center = wc[0];
    f.window_width = ww[0];
  }
  return f;
}

std::string Num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

std::string Mm(double m) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", m * 1e3);
  return buf;
}

}  // namespace

Result<std::vector<DicomSeries>> ScanDicom(const std::string& path) {
  gdcm::Trace::WarningOff();
  gdcm::Trace::ErrorOff();
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return NotFound(path + ": no such file or folder");
  std::vector<std::string> files;
  if (fs::is_directory(st) || fs::path(path).filename() == "DICOMDIR") {
    // A DICOMDIR's records point at files below its folder: scanning that
    // folder finds the same images without trusting the record paths.
    const std::string dir = fs::is_directory(st) ? path : fs::path(path).parent_path().string();
    gdcm::Directory d;
    d.Load(dir.empty() ? "." : dir, /*recursive=*/true);
    files = d.GetFilenames();
    std::sort(files.begin(), files.end());
  } else {
    files.push_back(path);
  }
  gdcm::Scanner scanner;
  for (const gdcm::Tag& t :
       {kSeriesUid, kPatientName, kStudyDescription, kSeriesDescription, kModality, kRows, kColumns,
        kPixelSpacing, kPosition, kOrientation, kFrames, kBitsAllocated, kSamplesPerPixel,
        kWindowCenter, kWindowWidth}) {
    scanner.AddTag(t);
  }
  scanner.Scan(files);  // false only when no file could be read at all
  std::map<std::string, DicomSeries> by_uid;
  int dicom_files = 0;
  for (const std::string& file : files) {
    if (!scanner.IsKey(file.c_str())) continue;  // not DICOM
    ++dicom_files;
    if (!scanner.GetValue(file.c_str(), kRows) || !scanner.GetValue(file.c_str(), kColumns)) {
      continue;  // DICOMDIR, structured reports, presentation states: no image
    }
    DicomFileTags f = TagsOf(scanner, file);
    std::string uid = Trimmed(scanner.GetValue(file.c_str(), kSeriesUid));
    DicomSeries& s = by_uid[uid];
    s.uid = uid;
    s.files.push_back(std::move(f));
  }
  if (by_uid.empty()) {
    return InvalidArgument(path + ": no DICOM image series (" + std::to_string(files.size()) +
                           " files, " + std::to_string(dicom_files) + " DICOM, none an image)");
  }
  std::vector<DicomSeries> out;
  for (auto& [uid, s] : by_uid) out.push_back(std::move(s));
  return out;
}

Result<SliceOrder> SortSlices(const DicomSeries& s, const DicomLoadOptions& o) {
  const DicomFileTags& first = s.files.front();
  for (const DicomFileTags& f : s.files) {
    if (f.frames != 1) {
      return Unimplemented(f.path + ": " + std::to_string(f.frames) +
                           " frames in a series of several files (one multi-frame file, or "
                           "single-frame files)");
    }
    if (!f.has_position || !f.has_orientation) {
      return InvalidArgument(f.path + ": no Image " +
                             std::string(f.has_position ? "Orientation" : "Position") +
                             " (Patient): cannot place the slice");
    }
    if (f.rows != first.rows || f.columns != first.columns) {
      return InvalidArgument(f.path + ": " + std::to_string(f.columns) + "x" +
                             std::to_string(f.rows) + " pixels, the series' first slice " +
                             first.path + " has " + std::to_string(first.columns) + "x" +
                             std::to_string(first.rows));
    }
    if ((f.row_dir - first.row_dir).norm() > 1e-4 || (f.col_dir - first.col_dir).norm() > 1e-4) {
      return InvalidArgument(f.path + ": Image Orientation (Patient) differs from " + first.path +
                             " (mixed orientations in one series)");
    }
    if ((f.pixel_spacing_mm - first.pixel_spacing_mm).norm() > 1e-4) {
      return InvalidArgument(f.path + ": Pixel Spacing differs from " + first.path);
    }
  }
  if (s.files.size() < 2) {
    return InvalidArgument(first.path + ": series " + s.uid +
                           " has one slice; a volume needs at least 2");
  }
  const Eigen::Vector3d n = SliceNormal(first);
  SliceOrder order;
  for (const DicomFileTags& f : s.files) order.slices.push_back(&f);
  std::stable_sort(order.slices.begin(), order.slices.end(),
                   [&](const DicomFileTags* a, const DicomFileTags* b) {
                     return a->position_mm.dot(n) < b->position_mm.dot(n);
                   });
  std::vector<double> steps;
  for (size_t i = 1; i < order.slices.size(); ++i) {
    steps.push_back((order.slices[i]->position_mm - order.slices[i - 1]->position_mm).dot(n));
  }
  std::vector<double> sorted = steps;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (size_t i = 0; i < steps.size(); ++i) {
    const DicomFileTags& a = *order.slices[i];
    const DicomFileTags& b = *order.slices[i + 1];
    if (steps[i] < 1e-3) {
      return InvalidArgument(b.path + ": at the same position along the slice normal as " + a.path +
                             " (duplicate slice)");
    }
    if (median < 1e-3) return InvalidArgument(first.path + ": slices share positions");
    if (steps[i] >= 1.5 * median) {
      return InvalidArgument(b.path + ": missing slice(s) before it: a " + Num(steps[i]) +
                             " mm step after " + a.path + ", the series steps " + Num(median) +
                             " mm");
    }
    if (std::abs(steps[i] - median) > o.slice_spacing_tolerance * median + 0.01) {
      return InvalidArgument(b.path + ": uneven slice spacing: " + Num(steps[i]) + " mm after " +
                             a.path + ", the series steps " + Num(median) + " mm (not resampled)");
    }
    const Eigen::Vector3d d = b.position_mm - a.position_mm;
    const double tilt = std::atan2(d.cross(n).norm(), d.dot(n));
    if (tilt > o.tilt_tolerance_rad) {
      return InvalidArgument(b.path + ": gantry tilt: the step from " + a.path + " is " +
                             Num(tilt * 180 / M_PI) +
                             " degrees off the slice normal (not resampled)");
    }
  }
  order.step_mm = median;
  return order;
}

DicomSeriesInfo DicomInfoOf(const DicomSeries& s) {
  DicomSeriesInfo info;
  const DicomFileTags& f = s.files.front();
  info.uid = s.uid;
  info.patient = f.patient;
  info.study = f.study;
  info.description = f.description;
  info.modality = f.modality;
  info.files = static_cast<int>(s.files.size());
  int slices = s.files.size() == 1 ? f.frames : static_cast<int>(s.files.size());
  info.size = {f.columns, f.rows, slices};
  if (f.has_pixel_spacing) {
    info.spacing_m.x() = f.pixel_spacing_mm[1] * 1e-3;
    info.spacing_m.y() = f.pixel_spacing_mm[0] * 1e-3;
  }
  std::vector<double> d;
  for (const DicomFileTags& g : s.files)
    if (g.has_position) d.push_back(g.position_mm.dot(SliceNormal(f)));
  std::sort(d.begin(), d.end());
  std::vector<double> steps;
  for (size_t i = 1; i < d.size(); ++i) steps.push_back(d[i] - d[i - 1]);
  if (!steps.empty()) {
    std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
    info.spacing_m.z() = steps[steps.size() / 2] * 1e-3;
  }
  return info;
}

Result<const DicomSeries*> SelectDicomSeries(const std::vector<DicomSeries>& series,
                                             const std::string& which, const std::string& path) {
  if (which.empty()) {
    if (series.size() == 1) return &series.front();
    std::string list;
    for (size_t i = 0; i < series.size(); ++i) {
      const DicomSeriesInfo info = DicomInfoOf(series[i]);
      list += (i ? "; " : "") + std::to_string(i) + " " + info.uid + " " + info.modality + " " +
              std::to_string(info.size[0]) + "x" + std::to_string(info.size[1]) + "x" +
              std::to_string(info.size[2]) +
              (info.description.empty() ? "" : " '" + info.description + "'");
    }
    return InvalidArgument(path + ": " + std::to_string(series.size()) +
                           " series, choose one with --series UID|INDEX: " + list);
  }
  for (const DicomSeries& s : series)
    if (s.uid == which) return &s;
  if (!which.empty() && std::all_of(which.begin(), which.end(), ::isdigit) && which.size() < 9) {
    size_t index = std::stoul(which);
    if (index < series.size()) return &series[index];
  }
  return InvalidArgument(path + ": --series " + which + ": no such series (" +
                         std::to_string(series.size()) + " series: indices 0.." +
                         std::to_string(series.size() - 1) + " or their UIDs)");
}

}  // namespace volume_internal

Result<std::vector<DicomSeriesInfo>> ListDicomSeries(const std::string& path) {
  CVBAR_ASSIGN_OR_RETURN(const std::vector<volume_internal::DicomSeries> series,
                         volume_internal::ScanDicom(path));
  std::vector<DicomSeriesInfo> out;
  for (const auto& s : series) out.push_back(volume_internal::DicomInfoOf(s));
  return out;
}

std::string DicomSeriesLine(int index, const DicomSeriesInfo& info) {
  const Eigen::Vector3d& s = info.spacing_m;
  return std::to_string(index) + "  " + info.uid + "  " +
         (info.modality.empty() ? "?" : info.modality) + "  " + std::to_string(info.size[0]) + "x" +
         std::to_string(info.size[1]) + "x" + std::to_string(info.size[2]) + "  " +
         volume_internal::Mm(s.x()) + "x" + volume_internal::Mm(s.y()) + "x" +
         volume_internal::Mm(s.z()) + " mm  " + std::to_string(info.files) + " files  patient '" +
         info.patient + "'  study '" + info.study + "'  series '" + info.description + "'";
}

}  // namespace cvbar
