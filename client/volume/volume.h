// Volume: a scalar 3D image normalised to 8 bits for a GPU 3D texture.
//
// Sources: NRRD (LoadNrrd; client/volume/nrrd.h), NIfTI-1 single files
// (.nii, and .nii.gz read through zlib; both
// byte orders, detected from sizeof_hdr) with datatypes uint8, int16, uint16
// and float32, and headerless raw files described by RawVolumeSpec. Values
// go through the NIfTI scl_slope/scl_inter, then a window [low, high] of
// data values (data min/max, or percentiles) maps linearly onto 0..255.
//
// Layout: voxel (i, j, k) is voxels[i + dims[0] * (j + dims[1] * k)], i
// fastest, the order of both file formats and of a Vulkan 3D image.
// Spacing is in metres (NIfTI pixdim converted from its xyzt_units, mm when
// unspecified). ras_from_index holds the unit direction of each index axis
// in the anatomical RAS+ frame (x to the subject's right, y anterior, z
// superior), from the sform, else the qform, else the identity.
//
//   Result<Volume> v = LoadVolume("/usr/share/mricron/templates/ch2.nii.gz");
//   // v->dims == {181, 217, 181}, v->spacing_m == {0.001, 0.001, 0.001}
//
// Every size read from a file is checked before anything is allocated: each
// dimension against the 3D image limit, the voxel bytes and vox_offset against
// the file size (for .nii.gz against the most a gzip file of that size can
// inflate to; the voxel buffer then grows only as the stream delivers bytes).
// Errors are one line naming the file and the field:
//   "x.nii: dim[1]: 16384 exceeds the 3D image limit 2048"
//   "ch2.nii.gz: truncated: expected 7109137 voxel bytes, got 12 (7109125 missing)"
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

// Colin27 (181 x 217 x 181, 1 mm, u8), Debian package mricron-data.
inline constexpr const char* kDefaultVolumePath = "/usr/share/mricron/templates/ch2.nii.gz";

// Scalars, or colour: kRgb8 / kRgba8 (NIfTI RGB24 / RGBA32, e.g. colour
// cryosections) keep their colour for the renderer, and their scalar (for
// the transfer function's opacity, the grids and the histogram) is the alpha
// channel, or for RGB the luma (Rec. 601).
enum class VoxelType { kU8, kI16, kU16, kF32, kRgb8, kRgba8 };
// "u8", "i16", "u16", "f32", "rgb8", "rgba8".
const char* VoxelTypeName(VoxelType type);
// Parses the names above. kInvalidArgument otherwise.
Result<VoxelType> ParseVoxelType(const std::string& name);
int VoxelTypeBytes(VoxelType type);

struct Volume {
  std::array<int, 3> dims = {0, 0, 0};
  Eigen::Vector3d spacing_m = Eigen::Vector3d::Constant(0.001);
  Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
  // True when ras_from_index came from the file (NIfTI sform/qform); false
  // for raw volumes, whose index axes are displayed as world x, y, z.
  bool anatomical = false;
  std::vector<uint8_t> voxels;  // normalised, dims product entries
  // 16-bit volumes (i16, u16, f32 sources): the same window onto 0..65535,
  // uploaded as R16_UNORM so Hounsfield data keeps its precision on the GPU;
  // empty for u8 sources. `voxels` (8 bits) stays for the CPU-side grids.
  std::vector<uint16_t> voxels16;
  // Colour volumes (rgb8, rgba8): 4 bytes per voxel, R G B and the scalar
  // (= voxels) in A; uploaded as R8G8B8A8_UNORM. Empty for scalar sources.
  std::vector<uint8_t> rgba;
  // Data values (after scl_slope/inter) that map to 0 and 255.
  double window_low = 0, window_high = 255;
  // The window the file suggests, data units [low, high] (DICOM Window
  // Center/Width); empty when it says nothing (NIfTI, raw).
  std::optional<std::array<double, 2>> suggested_window;
  VoxelType source_type = VoxelType::kU8;
  std::string source;  // path it was read from, or a name

  size_t voxel_count() const { return size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]); }
  uint8_t at(int i, int j, int k) const {
    return voxels[size_t(i) + size_t(dims[0]) * (size_t(j) + size_t(dims[1]) * size_t(k))];
  }
  // Physical size of the box, metres.
  Eigen::Vector3d extent_m() const {
    return {dims[0] * spacing_m.x(), dims[1] * spacing_m.y(), dims[2] * spacing_m.z()};
  }
};

// maxImageDimension3D that Mesa lavapipe reports; Vulkan guarantees >= 256.
inline constexpr int kDefaultMaxImageDimension3D = 2048;

struct VolumeLoadOptions {
  enum class Window { kMinMax, kPercentile };
  // Largest accepted dimension along each axis (the device's
  // maxImageDimension3D: the volume becomes one 3D image).
  int max_image_dimension_3d = kDefaultMaxImageDimension3D;
  Window window = Window::kMinMax;
  // With kPercentile: data values at these percentiles map to 0 and 255.
  double low_percentile = 0.5;
  double high_percentile = 99.5;
  // Checks 0 <= low_percentile < high_percentile <= 100 and
  // max_image_dimension_3d in [1, 65536].
  Status Check() const;
};

struct RawVolumeSpec {
  std::string path;
  std::array<int, 3> dims = {0, 0, 0};
  VoxelType type = VoxelType::kU8;
  Eigen::Vector3d spacing_m = Eigen::Vector3d::Constant(0.001);
  bool big_endian = false;
  int64_t header_bytes = 0;  // skipped before the first voxel
  // dims >= 1, spacing > 0, header_bytes >= 0 (names the field). The upper
  // limit on dims is VolumeLoadOptions::max_image_dimension_3d, checked on load.
  Status Check() const;
};

// NIfTI-1 .nii or .nii.gz. kNotFound (unreadable), kInvalidArgument (not
// NIfTI-1, two-file "ni1" pair, bad dim/pixdim/bitpix/vox_offset, a dim over
// the 3D image limit), kUnimplemented (other datatypes), kDataLoss (fewer
// voxel bytes than the header declares), kResourceExhausted (out of memory).
Result<Volume> LoadNifti(const std::string& path, const VolumeLoadOptions& options = {});
// Raw voxels (optionally gzip-compressed; detected by content). The same
// checks: dims against the 3D image limit, header_bytes + dims x type size
// against the file, kDataLoss when it is shorter.
Result<Volume> LoadRawVolume(const RawVolumeSpec& spec, const VolumeLoadOptions& options = {});
// A folder, a file named DICOMDIR or a file with the DICOM preamble ->
// LoadDicom (dicom_reader.h; its only series); .nii / .nii.gz -> LoadNifti;
// .nrrd / .nhdr -> LoadNrrd; anything else is kInvalidArgument("use a raw
// volume spec").
Result<Volume> LoadVolume(const std::string& path, const VolumeLoadOptions& options = {});

// NRRD .nrrd (attached data) or .nhdr (detached), raw or gzip (client/volume/
// nrrd.h lists the fields read). The same error kinds as LoadNifti, and
// kUnimplemented for an encoding, type, space or data file form not read.
Result<Volume> LoadNrrd(const std::string& path, const VolumeLoadOptions& options = {});

// Normalises already-decoded data values (i fastest) into a Volume.
// values.size() must equal the dims product (a bug otherwise). With
// keep_16_bits, voxels16 is filled too.
Volume NormaliseToU8(const std::vector<float>& values, std::array<int, 3> dims,
                     const Eigen::Vector3d& spacing_m, const VolumeLoadOptions& options,
                     bool keep_16_bits = false);
// The window NormaliseToU8 applies: values[i] in [low, high] (high > low)
// onto 0..255 in out8 and 0..65535 in out16 (either may be null), rounded,
// clamped; non-finite values become 0. For data streamed slice by slice.
void ApplyWindow(const float* values, size_t n, double low, double high, uint8_t* out8,
                 uint16_t* out16);

}  // namespace cvbar
