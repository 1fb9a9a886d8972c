// NRRD (.nrrd with attached data, .nhdr with a detached data file): the
// header parsed by hand (a text header; no library), and a slice reader for
// raw-encoded data so the brick writer can stream a volume larger than RAM.
// LoadNrrd (volume.h) is the whole-volume reader over both.
//
// Read: magic NRRD0001..NRRD0005; `type` (int8 .. uint64, float, double and
// the spec's aliases: "short", "unsigned char", "uchar", ...); `dimension` 3,
// or 4 when the first or last axis has size 1 (a trivial vector or time
// axis); `sizes`; `encoding` raw or gzip (gz); `endian`; `space` (RAS, LAS,
// LPS and their long names; scanner-xyz and 3D-right/left-handed carry no
// anatomical labels); `space dimension` 3; `space directions` (one vector per
// axis, `none` on the dropped axis), else `spacings`; `space origin`; `space
// units` (mm default, m, cm, um); `data file` (relative to the header);
// `line skip` (raw) and `byte skip` (>= 0, -1 for raw: the data ends the
// file). Comments `#`, key:=value pairs and the other fields are ignored.
//
// Orientation: the directions' unit vectors in the RAS+ frame (LPS x and y
// negated, LAS x), as Volume::ras_from_index carries NIfTI's sform, so a
// patient's left lands where the NIfTI path puts it; spacing is the vectors'
// lengths. Refused, naming the field: zero, non-finite or linearly dependent
// direction vectors, the LIST and %d data file forms, encodings other than
// raw and gzip, time spaces (RAST ...), any other dimension.
//
// Every size is checked before anything is allocated: sizes against the
// caller's axis limit and their product for overflow, byte skip and the voxel
// bytes against the data file (for gzip against the most its compressed bytes
// can inflate to). Errors are one line naming the file and the field:
//   "ct.nhdr: sizes[2]: 1000000 exceeds the 3D image limit 2048"
//   "ct.raw: has 4096 bytes, needs 8192 (byte skip 0 + 8192 voxel bytes, 16x16x16 int16)"
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {

enum class NrrdType {
  kInt8,
  kUint8,
  kInt16,
  kUint16,
  kInt32,
  kUint32,
  kInt64,
  kUint64,
  kFloat,
  kDouble
};
// "int8", ..., "float", "double" (the spec's canonical names).
const char* NrrdTypeName(NrrdType type);
int NrrdTypeBytes(NrrdType type);
// The Volume::source_type a NRRD type loads as: uint8 -> u8, int16 -> i16,
// uint16 -> u16 (as NIfTI's); every other type is decoded through float
// (f32), windowed and kept 16-bit like NIfTI f32.
VoxelType NrrdVoxelType(NrrdType type);

struct NrrdHeader {
  std::string path;       // the header file
  std::string data_path;  // the header itself (attached) or the detached data file
  bool gzip = false;
  // Raw: the first voxel's byte in data_path. Gzip: where the stream starts.
  int64_t data_offset = 0;
  int64_t inflated_skip = 0;  // gzip: byte skip, in the inflated bytes
  std::array<int, 3> dims = {0, 0, 0};
  NrrdType type = NrrdType::kUint8;
  bool big_endian = false;
  Eigen::Vector3d spacing_m = Eigen::Vector3d::Constant(0.001);
  Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
  bool anatomical = false;  // space is RAS, LAS or LPS (with directions)
  // Position of voxel (0, 0, 0), metres, in RAS (anatomical) or the space's
  // own axes; zero when absent. Volume has no origin: read and checked only.
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();
  uint64_t voxel_bytes = 0;   // dims product x NrrdTypeBytes
  std::string Shape() const;  // "16x16x16 int16"
};

// Parses and checks the header and its data file's size (see above).
// max_dim bounds each size (the 3D image limit for LoadNrrd, larger for the
// brick writer). kNotFound (unreadable header or data file),
// kInvalidArgument (bad field), kUnimplemented (encoding, type, space or
// data file form not read), kDataLoss (data file shorter than the sizes).
Result<NrrdHeader> ReadNrrdHeader(const std::string& path, int max_dim);

// Reads z slices of raw-encoded NRRD data with pread (never the whole file)
// as data values (floats, i fastest). Open refuses gzip (kInvalidArgument).
class NrrdSliceReader {
 public:
  static Result<std::unique_ptr<NrrdSliceReader>> Open(const NrrdHeader& header);
  ~NrrdSliceReader();
  NrrdSliceReader(const NrrdSliceReader&) = delete;
  NrrdSliceReader& operator=(const NrrdSliceReader&) = delete;
  const NrrdHeader& header() const { return header_; }
  // Slice z (0 <= z < dims[2]) into out (dims[0] * dims[1] floats).
  // kDataLoss (the file shrank or a read failed), naming the slice.
  Status ReadSlice(int z, float* out);

 private:
  NrrdSliceReader(int fd, NrrdHeader header) : fd_(fd), header_(std::move(header)) {}
  int fd_;
  NrrdHeader header_;
  std::vector<uint8_t> bytes_;
};

// n voxels of `type` (file order: `swap` when it differs from the host) to floats.
void DecodeNrrdValues(const uint8_t* bytes, size_t n, NrrdType type, bool swap, float* out);

}  // namespace cvbar
