// Volume's types and windowing (volume.h): voxel type names and sizes, the
// option checks, normalisation to 8/16 bits, and LoadVolume's choice of
// reader. The readers: nifti_reader.cc, raw_reader.cc (over volume_file.h),
// dicom_reader.cc.
#include "client/volume/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "client/volume/dicom_reader.h"

namespace cvbar {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

const char* VoxelTypeName(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return "u8";
    case VoxelType::kI16:
      return "i16";
    case VoxelType::kU16:
      return "u16";
    case VoxelType::kF32:
      return "f32";
    case VoxelType::kRgb8:
      return "rgb8";
    case VoxelType::kRgba8:
      return "rgba8";
  }
  return "?";
}

Result<VoxelType> ParseVoxelType(const std::string& name) {
  for (VoxelType t : {VoxelType::kU8, VoxelType::kI16, VoxelType::kU16, VoxelType::kF32,
                      VoxelType::kRgb8, VoxelType::kRgba8}) {
    if (name == VoxelTypeName(t)) return t;
  }
  return InvalidArgument("voxel type '" + name + "': use u8, i16, u16, f32, rgb8 or rgba8");
}

int VoxelTypeBytes(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return 1;
    case VoxelType::kI16:
    case VoxelType::kU16:
      return 2;
    case VoxelType::kF32:
    case VoxelType::kRgba8:
      return 4;
    case VoxelType::kRgb8:
      return 3;
  }
  return 1;
}

Status VolumeLoadOptions::Check() const {
  if (!(low_percentile >= 0 && low_percentile < high_percentile && high_percentile <= 100)) {
    return InvalidArgument(
        "volume_load.low_percentile/high_percentile: need 0 <= low < high <= 100");
  }
  if (max_image_dimension_3d < 1 || max_image_dimension_3d > 65536) {
    return InvalidArgument("volume_load.max_image_dimension_3d: " +
                           std::to_string(max_image_dimension_3d) + " is not in [1, 65536]");
  }
  return OkStatus();
}

Status RawVolumeSpec::Check() const {
  if (path.empty()) return InvalidArgument("raw.path: must not be empty");
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1) {
      return InvalidArgument(path + ": raw.dims[" + std::to_string(a) +
                             "]: " + std::to_string(dims[a]) + " must be >= 1");
    }
  }
  if (!(spacing_m.minCoeff() > 0)) return InvalidArgument("raw.spacing: must be > 0");
  if (header_bytes < 0) return InvalidArgument("raw.header_bytes: must be >= 0");
  return OkStatus();
}

Volume NormaliseToU8(const std::vector<float>& values, std::array<int, 3> dims,
                     const Eigen::Vector3d& spacing_m, const VolumeLoadOptions& options,
                     bool keep_16_bits) {
  Volume v;
  v.dims = dims;
  v.spacing_m = spacing_m;
  CVBAR_CHECK(values.size() == v.voxel_count());
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  if (options.window == VolumeLoadOptions::Window::kMinMax) {
    for (float x : values) {
      if (!std::isfinite(x)) continue;
      lo = std::min<double>(lo, x);
      hi = std::max<double>(hi, x);
    }
  } else {
    std::vector<float> finite;
    finite.reserve(values.size());
    for (float x : values)
      if (std::isfinite(x)) finite.push_back(x);
    if (!finite.empty()) {
      auto at = [&](double pct) {
        size_t k = static_cast<size_t>(std::llround(pct / 100.0 * double(finite.size() - 1)));
        std::nth_element(finite.begin(), finite.begin() + k, finite.end());
        return double(finite[k]);
      };
      lo = at(options.low_percentile);
      hi = at(options.high_percentile);
    }
  }
  if (!std::isfinite(lo)) lo = hi = 0;
  if (hi <= lo) hi = lo + 1;  // constant volume: everything maps to 0
  v.window_low = lo;
  v.window_high = hi;
  v.voxels.resize(values.size());
  if (keep_16_bits) v.voxels16.resize(values.size());
  ApplyWindow(values.data(), values.size(), lo, hi, v.voxels.data(),
              keep_16_bits ? v.voxels16.data() : nullptr);
  return v;
}

void ApplyWindow(const float* values, size_t n, double low, double high, uint8_t* out8,
                 uint16_t* out16) {
  const double scale = 255.0 / (high - low);
  const double scale16 = 65535.0 / (high - low);
  for (size_t i = 0; i < n; ++i) {
    const double x = values[i];
    const bool finite = std::isfinite(x);
    if (out8) {
      const double u = finite ? (x - low) * scale : 0.0;
      out8[i] = static_cast<uint8_t>(std::clamp(std::lround(u), 0L, 255L));
    }
    if (out16) {
      const double u = finite ? (x - low) * scale16 : 0.0;
      out16[i] = static_cast<uint16_t>(std::clamp(std::lround(u), 0L, 65535L));
    }
  }
}

Result<Volume> LoadVolume(const std::string& path, const VolumeLoadOptions& options) {
  if (IsDicomPath(path)) {
    DicomLoadOptions dicom;
    dicom.volume = options;
    return LoadDicom(path, dicom);
  }
  if (EndsWith(path, ".nii") || EndsWith(path, ".nii.gz")) return LoadNifti(path, options);
  if (EndsWith(path, ".nrrd") || EndsWith(path, ".nhdr")) return LoadNrrd(path, options);
  return InvalidArgument(
      path +
      ": unknown volume format (want .nii, .nii.gz, .nrrd or .nhdr; raw volumes need "
      "dims and a voxel type)");
}

}  // namespace cvbar
