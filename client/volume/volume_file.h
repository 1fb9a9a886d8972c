// Reading volume files, shared by the NIfTI and raw readers (nifti_reader.cc,
// raw_reader.cc): the gzip stream (zlib reads plain files too), what a file
// can hold before any header field is trusted, the size checks, and turning
// the voxel bytes into a Volume. Internal to cvbar_volume (not in HEADERS):
// the public API is volume.h.
#pragma once

#include <zlib.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {
namespace volume_internal {

// kRgb8 or kRgba8.
bool IsColour(VoxelType type);

// A colour volume from its packed bytes (RGB or RGBA, i fastest): colour
// kept as is, the scalar is alpha or, for RGB, the luma. No windowing: the
// bytes are already display values.
Volume ColourVolume(const std::vector<uint8_t>& bytes, size_t n, VoxelType type,
                    const std::array<int, 3>& dims, const Eigen::Vector3d& spacing);

// A gzFile that closes itself; zlib reads plain files transparently.
class GzReader {
 public:
  explicit GzReader(const std::string& path) : file_(gzopen(path.c_str(), "rb")) {
    if (file_) gzbuffer(file_, 1 << 18);
  }
  // The stream starting at byte `offset` of the file (NRRD attached data);
  // not ok() when the file cannot be opened or sought.
  GzReader(const std::string& path, int64_t offset);
  ~GzReader() {
    if (file_) gzclose(file_);
  }
  GzReader(const GzReader&) = delete;
  GzReader& operator=(const GzReader&) = delete;
  bool ok() const { return file_ != nullptr; }
  // Reads up to n bytes and returns the count read; a zlib error (a cut
  // or corrupt .gz stream) ends the read early and sets failed().
  int64_t Read(void* dst, int64_t n);
  bool failed() const { return failed_; }
  std::string Error();

 private:
  gzFile file_;
  bool failed_ = false;
};

// A T read from p (any alignment), its bytes reversed when `swap`.
template <typename T>
T Load(const uint8_t* p, bool swap) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  if (swap) {
    uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    std::reverse(b, b + sizeof(T));
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

// Decodes n voxels of `type` (file byte order: `swap` when it differs from
// the host) to floats through value = slope * raw + inter.
std::vector<float> Decode(const std::vector<uint8_t>& bytes, size_t n, VoxelType type, bool swap,
                          double slope, double inter);

// What a volume file can hold, known before any header field is trusted:
// its size on disk and whether it is gzip (zlib reads both through GzReader).
struct FileFacts {
  int64_t size = 0;
  bool gzip = false;
  // Upper bound on the bytes reading it can deliver: the size itself, or for
  // gzip the most deflate can inflate that many bytes to (1032:1 at best).
  int64_t max_content() const { return gzip ? size * 1032 + 1024 : size; }
};

// Its size and gzip magic. kNotFound (cannot stat or open), kInvalidArgument
// (not a regular file).
Result<FileFacts> Inspect(const std::string& path);

// Reads exactly `bytes` voxel bytes. For a gzip stream the buffer grows only
// as data arrives (never past `bytes`), so a header that lies about its size
// costs no more memory than the stream really holds.
Result<std::vector<uint8_t>> ReadVoxelBytes(GzReader& in, const std::string& path, size_t bytes,
                                            bool grow);

// Skips `bytes` bytes; kDataLoss "truncated before the first voxel".
Status Skip(GzReader& in, const std::string& path, int64_t bytes);

// dims[a] in [1, max_dim]; `field(a)` names the axis ("dim[1]", "raw.dims[0]").
template <typename FieldName>
Status CheckDims(const std::string& path, const std::array<int, 3>& dims, int max_dim,
                 FieldName field) {
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1) {
      return InvalidArgument(path + ": " + field(a) + ": " + std::to_string(dims[a]) +
                             " must be >= 1");
    }
    if (dims[a] > max_dim) {
      return InvalidArgument(path + ": " + field(a) + ": " + std::to_string(dims[a]) +
                             " exceeds the 3D image limit " + std::to_string(max_dim));
    }
  }
  return OkStatus();
}

// dims product x bytes per voxel, or nothing on overflow (not reachable with
// dims <= 65536, but a size read from a file is never multiplied unchecked).
std::optional<uint64_t> VoxelBytesOf(const std::array<int, 3>& dims, int bytes_per_voxel);

}  // namespace volume_internal
}  // namespace cvbar
