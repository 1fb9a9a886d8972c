// LoadDicom (dicom_reader.h): the selected series' slices checked and
// sorted along the slice normal, each file's sizes checked against its Pixel
// Data before GDCM reads it, decoded by gdcm::ImageReader (every transfer
// syntax GDCM decodes), rescaled and normalised to 16 bits.
#include "client/volume/dicom_reader.h"

#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmPixelFormat.h>
#include <gdcmReader.h>
#include <gdcmTag.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <new>
#include <numeric>

#include "client/volume/dicom_series.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

using volume_internal::DicomFileTags;
using volume_internal::DicomSeries;
using volume_internal::SliceNormal;

std::string Num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

// The slice geometry of a series of single-frame files: the order along
// the normal and the step, or the line refusing it.
struct SliceOrder {
  std::vector<const DicomFileTags*> slices;
  double step_mm = 1;
};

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

// The bytes one file's Pixel Data must hold when not compressed.
uint64_t NativeBytes(const DicomFileTags& f) {
  return uint64_t(f.rows) * uint64_t(f.columns) * uint64_t(std::max(f.frames, 0)) *
         uint64_t(std::max(f.samples_per_pixel, 1)) * uint64_t(std::max(f.bits_allocated, 0) / 8);
}

// Before GDCM reads a file (and allocates what its elements claim): its
// sizes against the 3D image limit, its Pixel Data element's length against
// its size on disk, and the native pixel bytes against that element.
Status CheckFileSizes(const DicomFileTags& f, int max_dim) {
  if (f.rows < 1 || f.columns < 1 || f.rows > max_dim || f.columns > max_dim) {
    return InvalidArgument(f.path + ": Rows " + std::to_string(f.rows) + " x Columns " +
                           std::to_string(f.columns) + ": each must be in [1, " +
                           std::to_string(max_dim) + "] (the 3D image limit)");
  }
  if (f.frames < 1 || f.frames > max_dim) {
    return InvalidArgument(f.path + ": Number of Frames " + std::to_string(f.frames) +
                           " is not in [1, " + std::to_string(max_dim) + "]");
  }
  if (f.bits_allocated != 8 && f.bits_allocated != 16 && f.bits_allocated != 32) {
    return Unimplemented(f.path + ": Bits Allocated " + std::to_string(f.bits_allocated) +
                         " (want 8, 16 or 32)");
  }
  if (f.samples_per_pixel != 1) {
    return Unimplemented(f.path + ": Samples per Pixel " + std::to_string(f.samples_per_pixel) +
                         ": colour DICOM images are not supported");
  }
  std::error_code ec;
  const uint64_t file_bytes = std::filesystem::file_size(f.path, ec);
  if (ec) return NotFound(f.path + ": cannot stat: " + ec.message());
  gdcm::Reader reader;
  reader.SetFileName(f.path.c_str());
  const gdcm::Tag pixel_data(0x7fe0, 0x0010);
  if (!reader.ReadSelectedTags({pixel_data}, /*readvalues=*/false)) {
    return DataLoss(f.path + ": GDCM cannot read the file up to its Pixel Data");
  }
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  if (!ds.FindDataElement(pixel_data)) return InvalidArgument(f.path + ": no Pixel Data");
  const gdcm::VL vl = ds.GetDataElement(pixel_data).GetVL();
  if (vl.IsUndefined()) return OkStatus();  // encapsulated (compressed): fragments checked by GDCM
  const uint64_t need = NativeBytes(f);
  const std::string claim = "Rows " + std::to_string(f.rows) + " x Columns " +
                            std::to_string(f.columns) + " x " + std::to_string(f.frames) +
                            " frame(s) x " + std::to_string(f.bits_allocated) + " bits need " +
                            std::to_string(need);
  // Reading skipped the value (seeking past it): where that seek ended is
  // where the Pixel Data ends, past the end of a truncated file.
  const uint64_t end = reader.GetStreamCurrentPosition();
  if (end > file_bytes) {
    return DataLoss(f.path + ": truncated: Pixel Data claims " + std::to_string(uint32_t(vl)) +
                    " bytes, " + std::to_string(end - file_bytes) + " past the end of the " +
                    std::to_string(file_bytes) + "-byte file (" + claim + ")");
  }
  if (need > uint64_t(uint32_t(vl))) {
    return DataLoss(f.path + ": Pixel Data holds " + std::to_string(uint32_t(vl)) + " bytes, " +
                    claim);
  }
  return OkStatus();
}

// One decoded file's pixels, rescaled, into `out` (frames x rows x columns
// values, i fastest).
Status DecodeFile(const DicomFileTags& f, float* out, bool* rescaled, bool* is_signed) {
  gdcm::ImageReader reader;
  reader.SetFileName(f.path.c_str());
  if (!reader.Read()) return DataLoss(f.path + ": GDCM cannot read the image");
  const gdcm::Image& image = reader.GetImage();
  const unsigned cols = image.GetDimension(0), rows = image.GetDimension(1);
  const unsigned frames = image.GetNumberOfDimensions() > 2 ? image.GetDimension(2) : 1;
  if (int(cols) != f.columns || int(rows) != f.rows || int(frames) != f.frames) {
    return DataLoss(f.path + ": the decoded image is " + std::to_string(cols) + "x" +
                    std::to_string(rows) + "x" + std::to_string(frames) + ", its header says " +
                    std::to_string(f.columns) + "x" + std::to_string(f.rows) + "x" +
                    std::to_string(f.frames));
  }
  const gdcm::PixelFormat pf = image.GetPixelFormat();
  const size_t n = size_t(cols) * rows * frames;
  int bytes = 0;
  switch (pf.GetScalarType()) {
    case gdcm::PixelFormat::UINT8:
    case gdcm::PixelFormat::INT8:
      bytes = 1;
      break;
    case gdcm::PixelFormat::UINT16:
    case gdcm::PixelFormat::INT16:
      bytes = 2;
      break;
    case gdcm::PixelFormat::UINT32:
    case gdcm::PixelFormat::INT32:
      bytes = 4;
      break;
    default:
      return Unimplemented(f.path + ": pixel type " + pf.GetScalarTypeAsString() +
                           " is not supported (want 8, 16 or 32-bit integers)");
  }
  if (pf.GetSamplesPerPixel() != 1) {
    return Unimplemented(f.path + ": colour DICOM images are not supported");
  }
  if (image.GetBufferLength() != n * bytes) {
    return DataLoss(f.path + ": GDCM decodes " + std::to_string(image.GetBufferLength()) +
                    " bytes, " + std::to_string(n * bytes) + " expected");
  }
  std::vector<char> buf(n * bytes);
  if (!image.GetBuffer(buf.data())) {
    return DataLoss(
        f.path + ": cannot decode the pixel data (transfer syntax " +
        std::string(reader.GetFile().GetHeader().GetDataSetTransferSyntax().GetString()) + ")");
  }
  const double slope = image.GetSlope(), inter = image.GetIntercept();
  if (slope != 1 || inter != 0) *rescaled = true;
  if (pf.GetPixelRepresentation() == 1) *is_signed = true;
  auto convert = [&](auto tag) {
    using T = decltype(tag);
    for (size_t i = 0; i < n; ++i) {
      T v;
      std::memcpy(&v, buf.data() + i * sizeof(T), sizeof(T));
      out[i] = static_cast<float>(slope * double(v) + inter);
    }
  };
  switch (pf.GetScalarType()) {
    case gdcm::PixelFormat::UINT8:
      convert(uint8_t{});
      break;
    case gdcm::PixelFormat::INT8:
      convert(int8_t{});
      break;
    case gdcm::PixelFormat::UINT16:
      convert(uint16_t{});
      break;
    case gdcm::PixelFormat::INT16:
      convert(int16_t{});
      break;
    case gdcm::PixelFormat::UINT32:
      convert(uint32_t{});
      break;
    default:
      convert(int32_t{});
      break;
  }
  return OkStatus();
}

// A multi-frame file's geometry as GDCM reads it (functional groups of an
// enhanced image included): row/column directions, origin and spacing.
Status MultiFrameGeometry(const DicomFileTags& f, Eigen::Matrix3d* lps_from_index,
                          Eigen::Vector3d* spacing_mm) {
  gdcm::ImageReader reader;
  reader.SetFileName(f.path.c_str());
  if (!reader.Read()) return DataLoss(f.path + ": GDCM cannot read the image");
  const gdcm::Image& image = reader.GetImage();
  const double* dc = image.GetDirectionCosines();
  Eigen::Vector3d r(dc[0], dc[1], dc[2]), c(dc[3], dc[4], dc[5]);
  if (!(r.norm() > 0.5 && c.norm() > 0.5))
    r = Eigen::Vector3d::UnitX(), c = Eigen::Vector3d::UnitY();
  lps_from_index->col(0) = r.normalized();
  lps_from_index->col(1) = c.normalized();
  lps_from_index->col(2) = r.normalized().cross(c.normalized());
  for (int a = 0; a < 3; ++a) (*spacing_mm)[a] = image.GetSpacing(a);
  if (!(spacing_mm->minCoeff() > 0) || !std::isfinite(spacing_mm->sum())) {
    return InvalidArgument(f.path + ": no usable pixel spacing / slice spacing");
  }
  return OkStatus();
}

Result<Volume> LoadDicomUnguarded(const std::string& path, const DicomLoadOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  CVBAR_ASSIGN_OR_RETURN(const std::vector<DicomSeries> all, volume_internal::ScanDicom(path));
  CVBAR_ASSIGN_OR_RETURN(const DicomSeries* series,
                         volume_internal::SelectDicomSeries(all, o.series, path));
  const int max_dim = o.volume.max_image_dimension_3d;
  const DicomFileTags& first = series->files.front();
  CVBAR_RETURN_IF_ERROR(CheckFileSizes(first, max_dim));
  std::vector<const DicomFileTags*> slices;
  Eigen::Matrix3d lps_from_index;
  Eigen::Vector3d spacing_mm;
  int depth = 0;
  if (series->files.size() == 1 && first.frames > 1) {
    CVBAR_RETURN_IF_ERROR(MultiFrameGeometry(first, &lps_from_index, &spacing_mm));
    slices.push_back(&first);
    depth = first.frames;
  } else {
    CVBAR_ASSIGN_OR_RETURN(SliceOrder order, SortSlices(*series, o));
    slices = order.slices;
    depth = static_cast<int>(slices.size());
    if (depth > max_dim) {
      return InvalidArgument(path + ": series " + series->uid + ": " + std::to_string(depth) +
                             " slices exceed the 3D image limit " + std::to_string(max_dim));
    }
    lps_from_index << first.row_dir, first.col_dir, SliceNormal(first);
    spacing_mm = {first.pixel_spacing_mm[1], first.pixel_spacing_mm[0], order.step_mm};
  }
  for (const DicomFileTags* f : slices) CVBAR_RETURN_IF_ERROR(CheckFileSizes(*f, max_dim));

  const std::array<int, 3> dims = {first.columns, first.rows, depth};
  const size_t per_file = size_t(first.columns) * first.rows * first.frames;
  std::vector<float> values(size_t(dims[0]) * dims[1] * dims[2]);
  bool rescaled = false, is_signed = false;
  for (size_t k = 0; k < slices.size(); ++k) {
    CVBAR_RETURN_IF_ERROR(
        DecodeFile(*slices[k], values.data() + k * per_file, &rescaled, &is_signed));
  }
  const bool wide = first.bits_allocated > 8 || rescaled;
  Volume v = NormaliseToU8(values, dims, spacing_mm * 1e-3, o.volume, /*keep_16_bits=*/wide);
  // LPS -> RAS: the patient's left (+x) and posterior (+y) flip.
  v.ras_from_index = Eigen::Vector3d(-1, -1, 1).asDiagonal() * lps_from_index;
  v.anatomical = true;
  v.source_type = !wide                     ? VoxelType::kU8
                  : (is_signed || rescaled) ? VoxelType::kI16
                                            : VoxelType::kU16;
  if (first.has_window) {
    v.suggested_window = std::array<double, 2>{first.window_center - first.window_width / 2,
                                               first.window_center + first.window_width / 2};
  }
  v.source = path;
  CVBAR_LOG(kInfo, "volume", "%s: DICOM series %s (%s), %dx%dx%d, %.3gx%.3gx%.3g mm", path.c_str(),
            series->uid.c_str(), first.modality.c_str(), dims[0], dims[1], dims[2], spacing_mm.x(),
            spacing_mm.y(), spacing_mm.z());
  return v;
}

}  // namespace

Status DicomLoadOptions::Check() const {
  CVBAR_RETURN_IF_ERROR(volume.Check());
  if (!(slice_spacing_tolerance >= 0 && slice_spacing_tolerance <= 0.5)) {
    return InvalidArgument("dicom.slice_spacing_tolerance: " + Num(slice_spacing_tolerance) +
                           " is not in [0, 0.5]");
  }
  if (!(tilt_tolerance_rad >= 0 && tilt_tolerance_rad <= 0.5)) {
    return InvalidArgument("dicom.tilt_tolerance_rad: " + Num(tilt_tolerance_rad) +
                           " is not in [0, 0.5]");
  }
  return OkStatus();
}

bool IsDicomPath(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return true;
  if (std::filesystem::path(path).filename() == "DICOMDIR") return true;
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  in.seekg(128);
  return in.read(magic, 4) && std::memcmp(magic, "DICM", 4) == 0;
}

// As LoadNifti: a series that passes every check can still be too big.
Result<Volume> LoadDicom(const std::string& path, const DicomLoadOptions& options) {
  try {
    return LoadDicomUnguarded(path, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(path + ": out of memory while loading the DICOM series");
  } catch (const std::exception& e) {  // GDCM throws on some malformed files
    return DataLoss(path + ": GDCM: " + e.what());
  }
}

}  // namespace cvbar
