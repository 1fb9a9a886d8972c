// The NRRD reader (LoadNrrd in volume.h; nrrd.h): raw data read slice by
// slice with pread (NrrdSliceReader, which the brick writer streams from),
// gzip data through the shared gzip stream, then windowed as NIfTI is.
#include <fcntl.h>
#include <unistd.h>

#include <bit>
#include <cerrno>
#include <cstring>
#include <new>

#include "client/volume/nrrd.h"
#include "client/volume/volume.h"
#include "client/volume/volume_file.h"

namespace cvbar {
namespace {

using namespace volume_internal;  // client/volume/volume_file.h

bool SwapFor(const NrrdHeader& h) {
  return h.big_endian != (std::endian::native == std::endian::big);
}

Result<Volume> LoadNrrdUnguarded(const std::string& path, const VolumeLoadOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_ASSIGN_OR_RETURN(const NrrdHeader h, ReadNrrdHeader(path, options.max_image_dimension_3d));
  const size_t n = size_t(h.dims[0]) * size_t(h.dims[1]) * size_t(h.dims[2]);
  std::vector<float> values(n);
  if (h.gzip) {
    GzReader in(h.data_path, h.data_offset);
    if (!in.ok()) return NotFound(h.data_path + ": cannot open: " + std::strerror(errno));
    CVBAR_RETURN_IF_ERROR(Skip(in, h.data_path, h.inflated_skip));
    // Grows with the stream: a header that lies costs only what it holds.
    CVBAR_ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes,
                           ReadVoxelBytes(in, h.data_path, h.voxel_bytes, /*grow=*/true));
    DecodeNrrdValues(bytes.data(), n, h.type, SwapFor(h), values.data());
  } else {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<NrrdSliceReader> reader, NrrdSliceReader::Open(h));
    const size_t slice = size_t(h.dims[0]) * size_t(h.dims[1]);
    for (int z = 0; z < h.dims[2]; ++z) {
      CVBAR_RETURN_IF_ERROR(reader->ReadSlice(z, values.data() + slice * size_t(z)));
    }
  }
  const VoxelType type = NrrdVoxelType(h.type);
  Volume v = NormaliseToU8(values, h.dims, h.spacing_m, options, type != VoxelType::kU8);
  v.ras_from_index = h.ras_from_index;
  v.anatomical = h.anatomical;
  v.source_type = type;
  v.source = path;
  return v;
}

}  // namespace

const char* NrrdTypeName(NrrdType type) {
  switch (type) {
    case NrrdType::kInt8:
      return "int8";
    case NrrdType::kUint8:
      return "uint8";
    case NrrdType::kInt16:
      return "int16";
    case NrrdType::kUint16:
      return "uint16";
    case NrrdType::kInt32:
      return "int32";
    case NrrdType::kUint32:
      return "uint32";
    case NrrdType::kInt64:
      return "int64";
    case NrrdType::kUint64:
      return "uint64";
    case NrrdType::kFloat:
      return "float";
    case NrrdType::kDouble:
      return "double";
  }
  return "?";
}

int NrrdTypeBytes(NrrdType type) {
  switch (type) {
    case NrrdType::kInt8:
    case NrrdType::kUint8:
      return 1;
    case NrrdType::kInt16:
    case NrrdType::kUint16:
      return 2;
    case NrrdType::kInt32:
    case NrrdType::kUint32:
    case NrrdType::kFloat:
      return 4;
    case NrrdType::kInt64:
    case NrrdType::kUint64:
    case NrrdType::kDouble:
      return 8;
  }
  return 1;
}

VoxelType NrrdVoxelType(NrrdType type) {
  switch (type) {
    case NrrdType::kUint8:
      return VoxelType::kU8;
    case NrrdType::kInt16:
      return VoxelType::kI16;
    case NrrdType::kUint16:
      return VoxelType::kU16;
    default:
      return VoxelType::kF32;
  }
}

std::string NrrdHeader::Shape() const {
  return std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" + std::to_string(dims[2]) +
         " " + NrrdTypeName(type);
}

void DecodeNrrdValues(const uint8_t* p, size_t n, NrrdType type, bool swap, float* out) {
  const int step = NrrdTypeBytes(type);
  for (size_t i = 0; i < n; ++i, p += step) {
    switch (type) {
      case NrrdType::kInt8:
        out[i] = static_cast<float>(static_cast<int8_t>(*p));
        break;
      case NrrdType::kUint8:
        out[i] = static_cast<float>(*p);
        break;
      case NrrdType::kInt16:
        out[i] = static_cast<float>(Load<int16_t>(p, swap));
        break;
      case NrrdType::kUint16:
        out[i] = static_cast<float>(Load<uint16_t>(p, swap));
        break;
      case NrrdType::kInt32:
        out[i] = static_cast<float>(Load<int32_t>(p, swap));
        break;
      case NrrdType::kUint32:
        out[i] = static_cast<float>(Load<uint32_t>(p, swap));
        break;
      case NrrdType::kInt64:
        out[i] = static_cast<float>(Load<int64_t>(p, swap));
        break;
      case NrrdType::kUint64:
        out[i] = static_cast<float>(Load<uint64_t>(p, swap));
        break;
      case NrrdType::kFloat:
        out[i] = Load<float>(p, swap);
        break;
      case NrrdType::kDouble:
        out[i] = static_cast<float>(Load<double>(p, swap));
        break;
    }
  }
}

Result<std::unique_ptr<NrrdSliceReader>> NrrdSliceReader::Open(const NrrdHeader& header) {
  if (header.gzip) {
    return InvalidArgument(header.path + ": encoding: gzip cannot be read by slices");
  }
  const int fd = ::open(header.data_path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return NotFound(header.data_path + ": cannot open: " + std::strerror(errno));
  return std::unique_ptr<NrrdSliceReader>(new NrrdSliceReader(fd, header));
}

NrrdSliceReader::~NrrdSliceReader() { ::close(fd_); }

Status NrrdSliceReader::ReadSlice(int z, float* out) {
  const NrrdHeader& h = header_;
  const size_t count = size_t(h.dims[0]) * size_t(h.dims[1]);
  const size_t bytes = count * size_t(NrrdTypeBytes(h.type));
  bytes_.resize(bytes);
  const off_t at = off_t(h.data_offset) + off_t(bytes) * z;
  size_t done = 0;
  while (done < bytes) {
    const ssize_t n = ::pread(fd_, bytes_.data() + done, bytes - done, at + off_t(done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      return DataLoss(h.data_path + ": slice " + std::to_string(z) + ": " +
                      (n < 0 ? std::strerror(errno) : "unexpected end of file"));
    }
    done += size_t(n);
  }
  DecodeNrrdValues(bytes_.data(), count, h.type, SwapFor(h), out);
  return OkStatus();
}

// A volume that passes every check can still be too big for this machine:
// std::bad_alloc stops here as a Status instead of aborting the process.
Result<Volume> LoadNrrd(const std::string& path, const VolumeLoadOptions& options) {
  try {
    return LoadNrrdUnguarded(path, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(path + ": out of memory while loading the volume");
  }
}

}  // namespace cvbar
