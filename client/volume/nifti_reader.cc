// The NIfTI-1 reader (LoadNifti in volume.h): the 348-byte header parsed
// and every field checked against the file before the voxels are read.
#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <optional>

#include "client/volume/volume.h"
#include "client/volume/volume_file.h"

namespace cvbar {
namespace {

using namespace volume_internal;  // client/volume/volume_file.h

// NIfTI-1 header field offsets (nifti1.h), 348 bytes in all.
constexpr int kHeaderBytes = 348;
constexpr int kOffDim = 40;
constexpr int kOffDatatype = 70;
constexpr int kOffBitpix = 72;
constexpr int kOffPixdim = 76;
constexpr int kOffVoxOffset = 108;
constexpr int kOffSclSlope = 112;
constexpr int kOffSclInter = 116;
constexpr int kOffXyztUnits = 123;
constexpr int kOffQformCode = 252;
constexpr int kOffSformCode = 254;
constexpr int kOffQuatern = 256;
constexpr int kOffSrow = 280;
constexpr int kOffMagic = 344;

constexpr int kDtU8 = 2, kDtI16 = 4, kDtF32 = 16, kDtRgb24 = 128, kDtU16 = 512, kDtRgba32 = 2304;

std::string DatatypeName(int dt) {
  switch (dt) {
    case 1:
      return "binary";
    case 8:
      return "int32";
    case 32:
      return "complex64";
    case 64:
      return "float64";
    case 128:
      return "rgb24";
    case 256:
      return "int8";
    case 768:
      return "uint32";
    case 1024:
      return "int64";
    case 1280:
      return "uint64";
    case 1536:
      return "float128";
    case 1792:
      return "complex128";
    case 2304:
      return "rgba32";
    default:
      return "unknown";
  }
}

// "1e+30", "nan", "352": a float header field as a user would write it.
std::string FloatText(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

Result<Volume> LoadNiftiUnguarded(const std::string& path, const VolumeLoadOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_ASSIGN_OR_RETURN(const FileFacts facts, Inspect(path));
  GzReader in(path);
  if (!in.ok()) return NotFound(path + ": cannot open: " + std::strerror(errno));
  uint8_t h[kHeaderBytes];
  int64_t got = in.Read(h, kHeaderBytes);
  if (in.failed()) return DataLoss(path + ": " + in.Error());
  if (got < kHeaderBytes) {
    return InvalidArgument(path + ": not a NIfTI-1 file: " + std::to_string(got) +
                           " bytes, shorter than the 348-byte header");
  }
  int32_t size_le = Load<int32_t>(h, false);
  bool swap = false;
  if (size_le != kHeaderBytes) {
    if (Load<int32_t>(h, true) == kHeaderBytes) {
      swap = true;
    } else if (size_le == 540 || Load<int32_t>(h, true) == 540) {
      return Unimplemented(path + ": NIfTI-2 is not supported (only NIfTI-1)");
    } else {
      return InvalidArgument(path + ": not a NIfTI-1 file (sizeof_hdr " + std::to_string(size_le) +
                             ")");
    }
  }
  if (std::memcmp(h + kOffMagic, "ni1\0", 4) == 0) {
    return InvalidArgument(path + ": a two-file NIfTI (.hdr/.img) header; use a single .nii");
  }
  if (std::memcmp(h + kOffMagic, "n+1\0", 4) != 0) {
    return InvalidArgument(path + ": not a NIfTI-1 file (magic is not \"n+1\")");
  }

  int16_t dim[8];
  for (int i = 0; i < 8; ++i) dim[i] = Load<int16_t>(h + kOffDim + 2 * i, swap);
  if (dim[0] < 3 || dim[0] > 7) {
    return InvalidArgument(path + ": dim[0]: " + std::to_string(dim[0]) +
                           " is not in [3, 7] (need a 3D volume)");
  }
  std::array<int, 3> dims = {dim[1], dim[2], dim[3]};
  CVBAR_RETURN_IF_ERROR(CheckDims(path, dims, options.max_image_dimension_3d,
                                  [](int a) { return "dim[" + std::to_string(a + 1) + "]"; }));
  // Higher dimensions (time, components): the first 3D volume is used.

  const int datatype = Load<int16_t>(h + kOffDatatype, swap);
  VoxelType type;
  switch (datatype) {
    case kDtU8:
      type = VoxelType::kU8;
      break;
    case kDtI16:
      type = VoxelType::kI16;
      break;
    case kDtU16:
      type = VoxelType::kU16;
      break;
    case kDtF32:
      type = VoxelType::kF32;
      break;
    case kDtRgb24:
      type = VoxelType::kRgb8;
      break;
    case kDtRgba32:
      type = VoxelType::kRgba8;
      break;
    default:
      return Unimplemented(path + ": datatype " + std::to_string(datatype) + " (" +
                           DatatypeName(datatype) +
                           ") is not supported; use u8, i16, u16, f32, rgb24 or rgba32");
  }
  const int bitpix = Load<int16_t>(h + kOffBitpix, swap);
  if (bitpix != 8 * VoxelTypeBytes(type)) {
    return InvalidArgument(path + ": bitpix: " + std::to_string(bitpix) +
                           " does not match datatype " + std::to_string(datatype) + " (" +
                           VoxelTypeName(type) + ", " + std::to_string(8 * VoxelTypeBytes(type)) +
                           " bits)");
  }

  float pixdim[8];
  for (int i = 0; i < 8; ++i) pixdim[i] = Load<float>(h + kOffPixdim + 4 * i, swap);
  const int space_units = h[kOffXyztUnits] & 0x07;
  double unit_m = 1e-3;                 // NIFTI_UNITS_MM, also assumed when unknown (0)
  if (space_units == 1) unit_m = 1.0;   // NIFTI_UNITS_METER
  if (space_units == 3) unit_m = 1e-6;  // NIFTI_UNITS_MICRON
  Eigen::Vector3d spacing;
  for (int a = 0; a < 3; ++a) {
    double s = std::abs(pixdim[a + 1]);
    if (!(s > 0) || !std::isfinite(s)) {
      return InvalidArgument(path + ": pixdim[" + std::to_string(a + 1) +
                             "] = " + std::to_string(pixdim[a + 1]) + " is not a voxel size");
    }
    spacing[a] = s * unit_m;
  }

  // vox_offset is a float: it is checked to be a whole byte offset inside the
  // file before it becomes an integer (a float -> int cast out of range is UB).
  const float vox_offset_f = Load<float>(h + kOffVoxOffset, swap);
  if (!std::isfinite(vox_offset_f)) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is not a finite number");
  }
  if (vox_offset_f < kHeaderBytes) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " points into the 348-byte header");
  }
  if (static_cast<double>(vox_offset_f) > static_cast<double>(facts.max_content())) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is past the end of the file (" +
                           (facts.gzip ? "at most " + std::to_string(facts.max_content()) +
                                             " bytes inflated from " + std::to_string(facts.size)
                                       : std::to_string(facts.size)) +
                           " bytes)");
  }
  if (vox_offset_f != std::floor(vox_offset_f)) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is not a whole byte offset");
  }
  const int64_t vox_offset = static_cast<int64_t>(vox_offset_f);
  const std::optional<uint64_t> data_bytes = VoxelBytesOf(dims, VoxelTypeBytes(type));
  if (!data_bytes) return InvalidArgument(path + ": dim[1..3]: the voxel count overflows");
  // Header and voxels must fit in what the file can deliver.
  const uint64_t needed = static_cast<uint64_t>(vox_offset) + *data_bytes;
  if (needed > static_cast<uint64_t>(facts.max_content())) {
    const std::string shape = std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                              std::to_string(dims[2]) + " " + VoxelTypeName(type);
    if (facts.gzip) {
      return DataLoss(path + ": truncated: vox_offset " + std::to_string(vox_offset) + " + " +
                      std::to_string(*data_bytes) + " voxel bytes (" + shape +
                      ") cannot inflate from a " + std::to_string(facts.size) + "-byte gzip file");
    }
    return DataLoss(path + ": truncated: vox_offset " + std::to_string(vox_offset) + " + " +
                    std::to_string(*data_bytes) + " voxel bytes (" + shape + ") = " +
                    std::to_string(needed) + " bytes, the file has " + std::to_string(facts.size) +
                    " (" + std::to_string(needed - facts.size) + " missing)");
  }
  double slope = Load<float>(h + kOffSclSlope, swap);
  double inter = Load<float>(h + kOffSclInter, swap);
  if (slope == 0 || !std::isfinite(slope)) {  // NIfTI: 0 means "no scaling"
    slope = 1;
    inter = 0;
  }
  if (!std::isfinite(inter)) inter = 0;

  // Orientation: sform if present, else qform, else the identity.
  Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
  bool anatomical = false;
  const int qform_code = Load<int16_t>(h + kOffQformCode, swap);
  const int sform_code = Load<int16_t>(h + kOffSformCode, swap);
  if (sform_code > 0) {
    Eigen::Matrix3d m;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) m(r, c) = Load<float>(h + kOffSrow + 16 * r + 4 * c, swap);
    bool good = true;
    for (int c = 0; c < 3; ++c) {
      double n = m.col(c).norm();
      if (!(n > 0))
        good = false;
      else
        m.col(c) /= n;
    }
    if (good) {
      ras_from_index = m;
      anatomical = true;
    }
  } else if (qform_code > 0) {
    double b = Load<float>(h + kOffQuatern, swap), c = Load<float>(h + kOffQuatern + 4, swap),
           d = Load<float>(h + kOffQuatern + 8, swap);
    double a = std::sqrt(std::max(0.0, 1.0 - (b * b + c * c + d * d)));
    Eigen::Quaterniond q(a, b, c, d);
    q.normalize();
    ras_from_index = q.toRotationMatrix();
    if (pixdim[0] < 0) ras_from_index.col(2) *= -1;  // qfac
    anatomical = true;
  }

  CVBAR_RETURN_IF_ERROR(Skip(in, path, vox_offset - kHeaderBytes));
  const size_t n = size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]);
  CVBAR_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes,
                         ReadVoxelBytes(in, path, *data_bytes, facts.gzip));

  Volume v;
  if (IsColour(type)) {
    v = ColourVolume(bytes, n, type, dims, spacing);
  } else if (type == VoxelType::kU8 && slope == 1 && inter == 0 &&
             options.window == VolumeLoadOptions::Window::kMinMax) {
    // Fast path (the common MRI template case): stretch min..max in integers.
    auto [mn, mx] = std::minmax_element(bytes.begin(), bytes.end());
    int lo = *mn, hi = *mx > *mn ? *mx : *mn + 1;
    v.dims = dims;
    v.spacing_m = spacing;
    v.window_low = lo;
    v.window_high = hi;
    if (lo != 0 || hi != 255) {
      for (uint8_t& x : bytes)
        x = static_cast<uint8_t>(((x - lo) * 255 + (hi - lo) / 2) / (hi - lo));
    }
    v.voxels = std::move(bytes);
  } else {
    v = NormaliseToU8(Decode(bytes, n, type, swap, slope, inter), dims, spacing, options,
                      type != VoxelType::kU8);
  }
  v.ras_from_index = ras_from_index;
  v.anatomical = anatomical;
  v.source_type = type;
  v.source = path;
  return v;
}

}  // namespace

// A volume that passes every check can still be too big for this machine:
// std::bad_alloc stops here as a Status instead of aborting the process.
Result<Volume> LoadNifti(const std::string& path, const VolumeLoadOptions& options) {
  try {
    return LoadNiftiUnguarded(path, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(path + ": out of memory while loading the volume");
  }
}

}  // namespace cvbar
