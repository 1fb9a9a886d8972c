// Slice sources: where the brick writer (brick_writer.h) reads its voxels,
// one z slice at a time, so a volume larger than RAM can be bricked. A loaded
// Volume, a raw u8/u16 file or a raw NRRD read with pread, or the procedural
// volume.
//
//   std::unique_ptr<SliceSource> src = MakeProceduralSource(256);
//   std::vector<uint8_t> slice(256 * 256);
//   Status st = src->ReadSlice(0, slice.data());
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "client/brick/brick_store.h"
#include "client/volume/dicom_reader.h"
#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {

// Where the voxels come from: z slices (x fastest, then y) of u8 or u16.
class SliceSource {
 public:
  struct Meta {
    std::array<int, 3> dims = {0, 0, 0};
    BrickVoxelType type = BrickVoxelType::kU8;
    Eigen::Vector3d spacing_m = Eigen::Vector3d::Constant(0.001);
    Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
    bool anatomical = false;
    double window_low = 0, window_high = 255;
    std::string name;
  };
  virtual ~SliceSource() = default;
  virtual const Meta& meta() const = 0;
  // Slice z (0 <= z < dims[2]) into out: dims[0] * dims[1] * voxel bytes.
  virtual Status ReadSlice(int z, uint8_t* out) = 0;
};

// A loaded volume (16 bits when it has voxels16, else its 8-bit voxels).
std::unique_ptr<SliceSource> MakeVolumeSource(Volume volume);
// A raw u8 or u16 file read slice by slice with pread (never whole): dims,
// header_bytes and byte order from the spec. Voxels are stored as they are
// (window 0..full scale). kInvalidArgument for other types or a bad spec,
// kNotFound (cannot open), kDataLoss (the file is shorter than the spec).
Result<std::unique_ptr<SliceSource>> MakeRawSource(const RawVolumeSpec& spec);
// A NRRD file (.nrrd / .nhdr). Raw encoding streams: the data read with
// pread twice, slice by slice (once for the data min/max, then windowed onto
// u16, or u8 for uint8 data), never whole, and each slice equals the one
// LoadNrrd + MakeVolumeSource would give; sizes up to 2^20 per axis. Gzip
// cannot seek, so it loads whole through LoadNrrd (the 3D image limit
// applies). The errors of ReadNrrdHeader / LoadNrrd (client/volume/nrrd.h).
Result<std::unique_ptr<SliceSource>> MakeNrrdSource(const std::string& path);
// A DICOM series (a folder, a DICOMDIR or one file; options.series picks
// one) streamed: DicomSliceReader opens it with LoadDicom's checks, then
// every slice file is decoded twice, one at a time (a first pass for the
// data min/max, then windowed onto u16, or u8 for unrescaled 8-bit data),
// so only one slice is in memory; each slice equals the one LoadDicom +
// MakeVolumeSource would give. One multi-frame file is decoded whole. The
// errors of LoadDicom (client/volume/dicom_reader.h).
Result<std::unique_ptr<SliceSource>> MakeDicomSource(const std::string& path,
                                                     const DicomLoadOptions& options = {});
// The deterministic procedural volume of size^3 u8 voxels (1 mm).
std::unique_ptr<SliceSource> MakeProceduralSource(int size);
// Its voxel: a pure function of (x, y, z, size). Zero outside the inscribed
// ball (radius size/2), a solid 255 core (radius size/4: white bricks), between them shells of
// 60 and 200 alternating in r^2, plus hashed noise in [0, 32).
uint8_t ProceduralVoxel(int x, int y, int z, int size);

}  // namespace cvbar
