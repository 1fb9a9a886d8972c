// The raw volume reader (LoadRawVolume in volume.h): headerless voxels,
// plain or gzip, described by a RawVolumeSpec and checked against the file.
#include <bit>
#include <cerrno>
#include <cstring>
#include <new>
#include <optional>

#include "client/volume/volume.h"
#include "client/volume/volume_file.h"

namespace cvbar {
namespace {

using namespace volume_internal;  // client/volume/volume_file.h

Result<Volume> LoadRawVolumeUnguarded(const RawVolumeSpec& spec, const VolumeLoadOptions& options) {
  CVBAR_RETURN_IF_ERROR(spec.Check());
  CVBAR_RETURN_IF_ERROR(options.Check());
  const std::string& path = spec.path;
  CVBAR_RETURN_IF_ERROR(CheckDims(path, spec.dims, options.max_image_dimension_3d,
                                  [](int a) { return "raw.dims[" + std::to_string(a) + "]"; }));
  CVBAR_ASSIGN_OR_RETURN(const FileFacts facts, Inspect(path));
  const std::optional<uint64_t> data_bytes = VoxelBytesOf(spec.dims, VoxelTypeBytes(spec.type));
  if (!data_bytes) return InvalidArgument(path + ": raw.dims: the voxel count overflows");
  if (spec.header_bytes > facts.max_content()) {
    return InvalidArgument(path + ": raw.header_bytes: " + std::to_string(spec.header_bytes) +
                           " is past the end of the file (" + std::to_string(facts.size) +
                           " bytes)");
  }
  const uint64_t needed = static_cast<uint64_t>(spec.header_bytes) + *data_bytes;
  if (needed > static_cast<uint64_t>(facts.max_content())) {
    const std::string shape = std::to_string(spec.dims[0]) + "x" + std::to_string(spec.dims[1]) +
                              "x" + std::to_string(spec.dims[2]) + " " + VoxelTypeName(spec.type);
    if (facts.gzip) {
      return DataLoss(path + ": raw.dims: " + std::to_string(*data_bytes) + " voxel bytes (" +
                      shape + ") cannot inflate from a " + std::to_string(facts.size) +
                      "-byte gzip file");
    }
    return DataLoss(path + ": raw.dims: header_bytes " + std::to_string(spec.header_bytes) + " + " +
                    std::to_string(*data_bytes) + " voxel bytes (" + shape + ") = " +
                    std::to_string(needed) + " bytes, the file has " + std::to_string(facts.size) +
                    " (" + std::to_string(needed - facts.size) + " missing)");
  }
  GzReader in(path);
  if (!in.ok()) return NotFound(path + ": cannot open: " + std::strerror(errno));
  CVBAR_RETURN_IF_ERROR(Skip(in, path, spec.header_bytes));
  const size_t n = size_t(spec.dims[0]) * size_t(spec.dims[1]) * size_t(spec.dims[2]);
  CVBAR_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes,
                         ReadVoxelBytes(in, path, *data_bytes, facts.gzip));
  const bool host_big = std::endian::native == std::endian::big;
  Volume v = IsColour(spec.type)
                 ? ColourVolume(bytes, n, spec.type, spec.dims, spec.spacing_m)
                 : NormaliseToU8(Decode(bytes, n, spec.type, spec.big_endian != host_big, 1.0, 0.0),
                                 spec.dims, spec.spacing_m, options, spec.type != VoxelType::kU8);
  v.source_type = spec.type;
  v.source = spec.path;
  return v;
}

}  // namespace

// A volume that passes every check can still be too big for this machine:
// std::bad_alloc stops here as a Status instead of aborting the process.
Result<Volume> LoadRawVolume(const RawVolumeSpec& spec, const VolumeLoadOptions& options) {
  try {
    return LoadRawVolumeUnguarded(spec, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(spec.path + ": out of memory while loading the volume");
  }
}

}  // namespace cvbar
