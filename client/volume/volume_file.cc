// Reading volume files: the gzip stream, file facts, byte decoding and the
// colour volume (volume_file.h).
#include "client/volume/volume_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <fstream>
#include <limits>

namespace cvbar {
namespace volume_internal {

bool IsColour(VoxelType type) { return type == VoxelType::kRgb8 || type == VoxelType::kRgba8; }

Volume ColourVolume(const std::vector<uint8_t>& bytes, size_t n, VoxelType type,
                    const std::array<int, 3>& dims, const Eigen::Vector3d& spacing) {
  Volume v;
  v.dims = dims;
  v.spacing_m = spacing;
  v.voxels.resize(n);
  v.rgba.resize(4 * n);
  const int step = VoxelTypeBytes(type);
  const uint8_t* p = bytes.data();
  for (size_t i = 0; i < n; ++i, p += step) {
    const uint8_t s =
        type == VoxelType::kRgba8
            ? p[3]
            : static_cast<uint8_t>((299 * p[0] + 587 * p[1] + 114 * p[2] + 500) / 1000);
    v.rgba[4 * i] = p[0];
    v.rgba[4 * i + 1] = p[1];
    v.rgba[4 * i + 2] = p[2];
    v.rgba[4 * i + 3] = s;
    v.voxels[i] = s;
  }
  v.window_low = 0;
  v.window_high = 255;
  return v;
}

GzReader::GzReader(const std::string& path, int64_t offset) : file_(nullptr) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;
  // gzdopen starts at the descriptor's position and closes it with the gzFile.
  if (::lseek(fd, static_cast<off_t>(offset), SEEK_SET) != static_cast<off_t>(offset) ||
      (file_ = gzdopen(fd, "rb")) == nullptr) {
    ::close(fd);
    return;
  }
  gzbuffer(file_, 1 << 18);
}

int64_t GzReader::Read(void* dst, int64_t n) {
  int64_t done = 0;
  auto* out = static_cast<uint8_t*>(dst);
  while (done < n) {
    unsigned chunk = static_cast<unsigned>(std::min<int64_t>(n - done, 1 << 30));
    int got = gzread(file_, out + done, chunk);
    if (got < 0) {
      failed_ = true;
      break;
    }
    if (got == 0) break;
    done += got;
  }
  return done;
}

std::string GzReader::Error() {
  int code = 0;
  const char* msg = gzerror(file_, &code);
  return msg ? msg : "read error";
}

std::vector<float> Decode(const std::vector<uint8_t>& bytes, size_t n, VoxelType type, bool swap,
                          double slope, double inter) {
  std::vector<float> out(n);
  const uint8_t* p = bytes.data();
  const int step = VoxelTypeBytes(type);
  for (size_t i = 0; i < n; ++i, p += step) {
    double raw = 0;
    switch (type) {
      case VoxelType::kU8:
        raw = *p;
        break;
      case VoxelType::kI16:
        raw = Load<int16_t>(p, swap);
        break;
      case VoxelType::kU16:
        raw = Load<uint16_t>(p, swap);
        break;
      case VoxelType::kF32:
        raw = Load<float>(p, swap);
        break;
      case VoxelType::kRgb8:  // colour never reaches Decode (ColourVolume)
      case VoxelType::kRgba8:
        raw = p[0];
        break;
    }
    out[i] = static_cast<float>(slope * raw + inter);
  }
  return out;
}

Result<FileFacts> Inspect(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) {
    return NotFound(path + ": cannot open: " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) return InvalidArgument(path + ": not a regular file");
  FileFacts f;
  f.size = st.st_size;
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path + ": cannot open: " + std::strerror(errno));
  unsigned char magic[2] = {0, 0};
  in.read(reinterpret_cast<char*>(magic), 2);
  f.gzip = in.gcount() == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
  return f;
}

Result<std::vector<uint8_t>> ReadVoxelBytes(GzReader& in, const std::string& path, size_t bytes,
                                            bool grow) {
  constexpr size_t kChunk = size_t{16} << 20;
  std::vector<uint8_t> data;
  size_t got = 0;
  if (!grow) data.resize(bytes);
  while (got < bytes) {
    const size_t want = std::min(kChunk, bytes - got);
    if (grow) {
      if (got + want > data.capacity()) {
        data.reserve(std::min(bytes, std::max(got + want, 2 * data.capacity())));
      }
      data.resize(got + want);
    }
    const int64_t n = in.Read(data.data() + got, static_cast<int64_t>(want));
    got += static_cast<size_t>(n);
    if (static_cast<size_t>(n) < want) break;
  }
  if (got < bytes) {
    return DataLoss(path + ": truncated: expected " + std::to_string(bytes) + " voxel bytes, got " +
                    std::to_string(got) + " (" + std::to_string(bytes - got) + " missing)" +
                    (in.failed() ? ": " + in.Error() : ""));
  }
  return data;
}

Status Skip(GzReader& in, const std::string& path, int64_t bytes) {
  std::vector<uint8_t> scratch(static_cast<size_t>(std::min<int64_t>(bytes, 1 << 16)));
  while (bytes > 0) {
    int64_t n = std::min<int64_t>(bytes, static_cast<int64_t>(scratch.size()));
    int64_t got = in.Read(scratch.data(), n);
    if (got < n) return DataLoss(path + ": truncated before the first voxel");
    bytes -= n;
  }
  return OkStatus();
}

std::optional<uint64_t> VoxelBytesOf(const std::array<int, 3>& dims, int bytes_per_voxel) {
  uint64_t n = static_cast<uint64_t>(bytes_per_voxel);
  for (int d : dims) {
    if (__builtin_mul_overflow(n, static_cast<uint64_t>(d), &n)) return std::nullopt;
  }
  if (n > static_cast<uint64_t>(std::numeric_limits<int64_t>::max() / 2)) return std::nullopt;
  return n;
}

}  // namespace volume_internal
}  // namespace cvbar
