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
#include <optional>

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

// The selected series checked and ordered: what LoadDicom and
// DicomSliceReader decode. files: the slices in order along the normal, or
// the one multi-frame file.
struct SlicePlan {
  std::vector<DicomFileTags> files;
  std::array<int, 3> dims = {0, 0, 0};
  Eigen::Matrix3d lps_from_index = Eigen::Matrix3d::Identity();
  Eigen::Vector3d spacing_mm = Eigen::Vector3d::Ones();
  std::string uid;
};

Result<SlicePlan> PlanSlices(const std::string& path, const DicomLoadOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  CVBAR_ASSIGN_OR_RETURN(const std::vector<DicomSeries> all, volume_internal::ScanDicom(path));
  CVBAR_ASSIGN_OR_RETURN(const DicomSeries* series,
                         volume_internal::SelectDicomSeries(all, o.series, path));
  const int max_dim = o.volume.max_image_dimension_3d;
  const DicomFileTags& first = series->files.front();
  CVBAR_RETURN_IF_ERROR(CheckFileSizes(first, max_dim));
  SlicePlan plan;
  plan.uid = series->uid;
  if (series->files.size() == 1 && first.frames > 1) {
    CVBAR_RETURN_IF_ERROR(MultiFrameGeometry(first, &plan.lps_from_index, &plan.spacing_mm));
    plan.files.push_back(first);
    plan.dims = {first.columns, first.rows, first.frames};
    return plan;
  }
  CVBAR_ASSIGN_OR_RETURN(volume_internal::SliceOrder order,
                         volume_internal::SortSlices(*series, o));
  const int depth = static_cast<int>(order.slices.size());
  if (depth > max_dim) {
    return InvalidArgument(path + ": series " + series->uid + ": " + std::to_string(depth) +
                           " slices exceed the 3D image limit " + std::to_string(max_dim));
  }
  for (const DicomFileTags* f : order.slices) {
    CVBAR_RETURN_IF_ERROR(CheckFileSizes(*f, max_dim));
    plan.files.push_back(*f);
  }
  plan.lps_from_index << first.row_dir, first.col_dir, SliceNormal(first);
  plan.spacing_mm = {first.pixel_spacing_mm[1], first.pixel_spacing_mm[0], order.step_mm};
  plan.dims = {first.columns, first.rows, depth};
  return plan;
}

// LPS -> RAS: the patient's left (+x) and posterior (+y) flip.
Eigen::Matrix3d RasFromIndex(const SlicePlan& plan) {
  return Eigen::Vector3d(-1, -1, 1).asDiagonal() * plan.lps_from_index;
}

std::optional<std::array<double, 2>> SuggestedWindow(const DicomFileTags& first) {
  if (!first.has_window) return std::nullopt;
  return std::array<double, 2>{first.window_center - first.window_width / 2,
                               first.window_center + first.window_width / 2};
}

// What LoadDicom keeps: 8 bits for unrescaled 8-bit data, else 16.
VoxelType SourceType(int bits_allocated, bool rescaled, bool is_signed) {
  if (bits_allocated <= 8 && !rescaled) return VoxelType::kU8;
  return is_signed || rescaled ? VoxelType::kI16 : VoxelType::kU16;
}

Result<Volume> LoadDicomUnguarded(const std::string& path, const DicomLoadOptions& o) {
  CVBAR_ASSIGN_OR_RETURN(const SlicePlan plan, PlanSlices(path, o));
  const DicomFileTags& first = plan.files.front();
  const std::array<int, 3>& dims = plan.dims;
  const size_t per_file = size_t(first.columns) * first.rows * first.frames;
  std::vector<float> values(size_t(dims[0]) * dims[1] * dims[2]);
  bool rescaled = false, is_signed = false;
  for (size_t k = 0; k < plan.files.size(); ++k) {
    CVBAR_RETURN_IF_ERROR(
        DecodeFile(plan.files[k], values.data() + k * per_file, &rescaled, &is_signed));
  }
  const VoxelType type = SourceType(first.bits_allocated, rescaled, is_signed);
  Volume v = NormaliseToU8(values, dims, plan.spacing_mm * 1e-3, o.volume,
                           /*keep_16_bits=*/type != VoxelType::kU8);
  v.ras_from_index = RasFromIndex(plan);
  v.anatomical = true;
  v.source_type = type;
  v.suggested_window = SuggestedWindow(first);
  v.source = path;
  CVBAR_LOG(kInfo, "volume", "%s: DICOM series %s (%s), %dx%dx%d, %.3gx%.3gx%.3g mm", path.c_str(),
            plan.uid.c_str(), first.modality.c_str(), dims[0], dims[1], dims[2],
            plan.spacing_mm.x(), plan.spacing_mm.y(), plan.spacing_mm.z());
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

struct DicomSliceReader::Impl {
  SlicePlan plan;
  bool rescaled = false, is_signed = false;
  std::vector<float> frames;  // a multi-frame file, decoded on the first read
};

Result<std::unique_ptr<DicomSliceReader>> DicomSliceReader::Open(const std::string& path,
                                                                 const DicomLoadOptions& options) {
  auto impl = std::make_unique<Impl>();
  try {
    CVBAR_ASSIGN_OR_RETURN(impl->plan, PlanSlices(path, options));
  } catch (const std::exception& e) {  // as LoadDicom
    return DataLoss(path + ": GDCM: " + e.what());
  }
  const SlicePlan& plan = impl->plan;
  std::unique_ptr<DicomSliceReader> r(new DicomSliceReader(std::move(impl)));
  r->dims_ = plan.dims;
  r->spacing_m_ = plan.spacing_mm * 1e-3;
  r->ras_from_index_ = RasFromIndex(plan);
  r->suggested_window_ = SuggestedWindow(plan.files.front());
  r->series_uid_ = plan.uid;
  return r;
}

DicomSliceReader::DicomSliceReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DicomSliceReader::~DicomSliceReader() = default;

VoxelType DicomSliceReader::source_type() const {
  return SourceType(impl_->plan.files.front().bits_allocated, impl_->rescaled, impl_->is_signed);
}

Status DicomSliceReader::ReadSlice(int k, float* out) {
  CVBAR_CHECK(k >= 0 && k < dims_[2]);
  const SlicePlan& plan = impl_->plan;
  const size_t n = size_t(dims_[0]) * size_t(dims_[1]);
  try {
    if (plan.files.size() == 1) {  // one multi-frame file: decoded once, whole
      if (impl_->frames.empty()) {
        impl_->frames.resize(n * size_t(dims_[2]));
        Status st =
            DecodeFile(plan.files[0], impl_->frames.data(), &impl_->rescaled, &impl_->is_signed);
        if (!st.ok()) {
          impl_->frames.clear();
          return st;
        }
      }
      std::memcpy(out, impl_->frames.data() + n * size_t(k), n * sizeof(float));
      return OkStatus();
    }
    return DecodeFile(plan.files[size_t(k)], out, &impl_->rescaled, &impl_->is_signed);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(plan.files[0].path + ": out of memory decoding the slice");
  } catch (const std::exception& e) {  // GDCM throws on some malformed files
    return DataLoss(plan.files[size_t(k) % plan.files.size()].path + ": GDCM: " + e.what());
  }
}

}  // namespace cvbar
