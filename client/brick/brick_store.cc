// The brick store reader (brick_store.h): Open maps the file and checks every
// header field, count and offset before use; ReadBrick and VerifyChecksums.
// The codecs and the CRC are in brick_codec.cc.
#include "client/brick/brick_store.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace cvbar {

static_assert(std::endian::native == std::endian::little, "the store format is little-endian");

namespace {

// "FILE: header field FIELD: WHAT".
std::string Field(const std::string& path, const std::string& field, const std::string& what) {
  return path + ": header field " + field + ": " + what;
}

// A double as it was read: shortest round-trip digits, "nan", "inf".
std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string Indexed(const char* name, int i) {
  return std::string(name) + "[" + std::to_string(i) + "]";
}

}  // namespace

Status CheckBrickVolumeFrame(const double spacing_m[3], const double ras_from_index[9],
                             double window_low, double window_high) {
  for (int a = 0; a < 3; ++a) {
    if (!(spacing_m[a] > 0) || !std::isfinite(spacing_m[a])) {
      return InvalidArgument(Indexed("spacing_m", a) + ": must be finite and > 0, got " +
                             Num(spacing_m[a]));
    }
  }
  for (int i = 0; i < 9; ++i) {
    if (!std::isfinite(ras_from_index[i])) {
      return InvalidArgument(Indexed("ras_from_index", i) + ": must be finite, got " +
                             Num(ras_from_index[i]));
    }
  }
  const double* m = ras_from_index;  // row-major
  const double det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
                     m[2] * (m[3] * m[7] - m[4] * m[6]);
  if (!std::isfinite(det) || !(std::abs(det) >= kMinRasDeterminant)) {
    return InvalidArgument("ras_from_index: singular, determinant " + Num(det) +
                           " (magnitude must be >= " + Num(kMinRasDeterminant) + ")");
  }
  if (!std::isfinite(window_low)) {
    return InvalidArgument("window_low: must be finite, got " + Num(window_low));
  }
  if (!std::isfinite(window_high)) {
    return InvalidArgument("window_high: must be finite, got " + Num(window_high));
  }
  if (!(window_high > window_low) || !std::isfinite(window_high - window_low)) {
    return InvalidArgument("window_high: must be > window_low (with a finite span), got " +
                           Num(window_high) + " (window_low " + Num(window_low) + ")");
  }
  return OkStatus();
}

std::string BrickName(const std::string& path, int level, int x, int y, int z) {
  return path + ": brick (level " + std::to_string(level) + ", " + std::to_string(x) + ", " +
         std::to_string(y) + ", " + std::to_string(z) + ")";
}

std::vector<std::array<int, 3>> BrickLevelDims(std::array<int, 3> dims, int edge) {
  std::vector<std::array<int, 3>> levels = {dims};
  while (std::max({dims[0], dims[1], dims[2]}) > edge) {
    for (int& d : dims) d = (d + 1) / 2;
    levels.push_back(dims);
  }
  return levels;
}

BrickStore::~BrickStore() {
  if (map_ != nullptr) munmap(const_cast<uint8_t*>(map_), map_bytes_);
  if (fd_ >= 0) close(fd_);
}

size_t BrickStore::brick_raw_bytes() const {
  const size_t e = size_t(header_->brick_edge) + 2;
  return e * e * e * size_t(BrickVoxelBytes(voxel_type()));
}

Result<std::unique_ptr<BrickStore>> BrickStore::Open(const std::string& path) {
  std::unique_ptr<BrickStore> s(new BrickStore());
  s->path_ = path;
  s->fd_ = open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (s->fd_ < 0) return NotFound(path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (fstat(s->fd_, &st) != 0) return NotFound(path + ": cannot stat: " + std::strerror(errno));
  const uint64_t size = uint64_t(st.st_size);
  if (size < sizeof(FileHeader)) {
    return DataLoss(path + ": truncated: " + std::to_string(size) + " bytes, the header needs 256");
  }
  void* map = mmap(nullptr, size, PROT_READ, MAP_SHARED, s->fd_, 0);
  if (map == MAP_FAILED) return Unavailable(path + ": mmap: " + std::strerror(errno));
  s->map_ = static_cast<const uint8_t*>(map);
  s->map_bytes_ = size;
  const FileHeader& h = *reinterpret_cast<const FileHeader*>(s->map_);
  s->header_ = &h;

  if (std::memcmp(h.magic, kBrickStoreMagic, 4) != 0) {
    return InvalidArgument(path + ": not a brick store (magic is not CVBS)");
  }
  if (h.version != kBrickStoreVersion) {
    return InvalidArgument(Field(path, "version", std::to_string(h.version) + " (expected 1)"));
  }
  if (BrickCrc32(&h, offsetof(FileHeader, header_crc)) != h.header_crc) {
    return DataLoss(path + ": header checksum mismatch");
  }
  if (h.file_bytes != size) {
    return DataLoss(path + ": truncated: " + std::to_string(size) + " of " +
                    std::to_string(h.file_bytes) + " bytes");
  }
  if (h.header_bytes != sizeof(FileHeader)) {
    return InvalidArgument(
        Field(path, "header_bytes", std::to_string(h.header_bytes) + " (expected 256)"));
  }
  if (h.voxel_type > uint32_t(BrickVoxelType::kU16)) {
    return InvalidArgument(
        Field(path, "voxel_type", std::to_string(h.voxel_type) + " (0 u8 or 1 u16)"));
  }
  for (int a = 0; a < 3; ++a) {
    if (h.dims[a] < 1 || h.dims[a] > (1 << 24)) {
      return InvalidArgument(
          Field(path, Indexed("dims", a), std::to_string(h.dims[a]) + " is not in [1, 2^24]"));
    }
  }
  if (Status frame =
          CheckBrickVolumeFrame(h.spacing_m, h.ras_from_index, h.window_low, h.window_high);
      !frame.ok()) {
    return InvalidArgument(path + ": header field " + frame.message());
  }
  if (h.anatomical > 1) {
    return InvalidArgument(Field(path, "anatomical", std::to_string(h.anatomical) + " (0 or 1)"));
  }
  if (!(h.black_limit >= 0 && h.black_limit <= h.white_limit && h.white_limit <= 1)) {
    return InvalidArgument(Field(path, "black_limit",
                                 "needs 0 <= black_limit <= white_limit <= 1, got " +
                                     Num(h.black_limit) + " and " + Num(h.white_limit)));
  }
  if (h.brick_edge < 4 || h.brick_edge > 512 || !std::has_single_bit(h.brick_edge)) {
    return InvalidArgument(Field(
        path, "brick_edge", std::to_string(h.brick_edge) + " is not a power of 2 in [4, 512]"));
  }
  if (h.border != 1) {
    return InvalidArgument(Field(path, "border", std::to_string(h.border) + " (expected 1)"));
  }
  if (h.entry_bytes != sizeof(BrickEntry)) {
    return InvalidArgument(
        Field(path, "entry_bytes", std::to_string(h.entry_bytes) + " (expected 128)"));
  }
  if (h.payload_alignment != kBrickPayloadAlignment) {
    return InvalidArgument(
        Field(path, "payload_alignment", std::to_string(h.payload_alignment) + " (expected 4096)"));
  }
  const std::vector<std::array<int, 3>> dims =
      BrickLevelDims({h.dims[0], h.dims[1], h.dims[2]}, int(h.brick_edge));
  if (h.level_count != dims.size()) {
    return InvalidArgument(Field(path, "level_count",
                                 std::to_string(h.level_count) + " does not match the dims (" +
                                     std::to_string(dims.size()) + " levels)"));
  }
  const uint64_t levels_end = sizeof(FileHeader) + uint64_t(h.level_count) * sizeof(LevelEntry);
  // Grids of up to 2^22 bricks per axis: their product can pass 2^64.
  uint64_t expected_bricks = 0;
  bool overflow = false;
  std::vector<uint64_t> first(dims.size());
  for (size_t l = 0; l < dims.size(); ++l) {
    first[l] = expected_bricks;
    uint64_t n = 1;
    for (int a = 0; a < 3; ++a) {
      overflow |=
          __builtin_mul_overflow(n, uint64_t((dims[l][a] + h.brick_edge - 1) / h.brick_edge), &n);
    }
    overflow |= __builtin_add_overflow(expected_bricks, n, &expected_bricks);
  }
  if (overflow) {
    return InvalidArgument(Field(path, "dims",
                                 "the brick grids (" + std::to_string(h.dims[0]) + " x " +
                                     std::to_string(h.dims[1]) + " x " + std::to_string(h.dims[2]) +
                                     " voxels, N = " + std::to_string(h.brick_edge) +
                                     ") count more than 2^64 bricks"));
  }
  if (h.brick_count != expected_bricks) {
    return InvalidArgument(Field(path, "brick_count",
                                 std::to_string(h.brick_count) + " does not match the dims (" +
                                     std::to_string(expected_bricks) + " bricks)"));
  }
  if (h.index_offset % 64 != 0 || h.index_offset < levels_end || h.index_offset > size ||
      (size - h.index_offset) / sizeof(BrickEntry) < h.brick_count) {
    return InvalidArgument(Field(path, "index_offset",
                                 std::to_string(h.index_offset) + ": the index of " +
                                     std::to_string(h.brick_count) +
                                     " entries does not fit the file"));
  }
  const uint64_t index_end = h.index_offset + h.brick_count * sizeof(BrickEntry);
  if (h.payload_offset % kBrickPayloadAlignment != 0 || h.payload_offset < index_end ||
      h.payload_offset > size) {
    return InvalidArgument(Field(path, "payload_offset",
                                 std::to_string(h.payload_offset) +
                                     " is not a multiple of 4096 in [index end " +
                                     std::to_string(index_end) + ", file size]"));
  }
  // The level table and the index share one checksum.
  uint32_t crc = BrickCrc32(s->map_ + sizeof(FileHeader), levels_end - sizeof(FileHeader));
  crc = BrickCrc32(s->map_ + h.index_offset, index_end - h.index_offset, crc);
  if (crc != h.index_crc) return DataLoss(path + ": index checksum mismatch");

  s->levels_ = reinterpret_cast<const LevelEntry*>(s->map_ + sizeof(FileHeader));
  s->entries_ = reinterpret_cast<const BrickEntry*>(s->map_ + h.index_offset);
  const int n = int(h.brick_edge);
  for (size_t l = 0; l < dims.size(); ++l) {
    const LevelEntry& le = s->levels_[l];
    for (int a = 0; a < 3; ++a) {
      if (le.dims[a] != dims[l][a] || le.grid[a] != (dims[l][a] + n - 1) / n) {
        return InvalidArgument(path + ": level " + std::to_string(l) +
                               ": dims and grid do not match the header's dims");
      }
    }
    if (le.first_brick != first[l]) {
      return InvalidArgument(path + ": level " + std::to_string(l) + ": first_brick " +
                             std::to_string(le.first_brick) + " (expected " +
                             std::to_string(first[l]) + ")");
    }
  }
  const uint32_t raw = uint32_t(s->brick_raw_bytes());
  for (size_t l = 0; l < dims.size(); ++l) {
    const LevelEntry& le = s->levels_[l];
    uint64_t i = le.first_brick;
    for (int z = 0; z < le.grid[2]; ++z) {
      for (int y = 0; y < le.grid[1]; ++y) {
        for (int x = 0; x < le.grid[0]; ++x, ++i) {
          const BrickEntry& e = s->entries_[i];
          const std::string name = BrickName(path, int(l), x, y, z);
          if (e.level != l || e.x != uint32_t(x) || e.y != uint32_t(y) || e.z != uint32_t(z)) {
            return InvalidArgument(name + ": index entry " + std::to_string(i) +
                                   " names another brick");
          }
          if (e.codec > uint8_t(BrickCodec::kPng)) {
            return InvalidArgument(name + ": codec " + std::to_string(e.codec));
          }
          if (e.raw_bytes != raw) {
            return InvalidArgument(name + ": raw_bytes " + std::to_string(e.raw_bytes) +
                                   " (expected " + std::to_string(raw) + ")");
          }
          const double full = h.voxel_type == uint32_t(BrickVoxelType::kU16) ? 65535 : 255;
          if (!(e.mean >= 0 && e.mean <= full) || e.min > e.max || e.max > full) {
            return InvalidArgument(name + ": stats out of range");
          }
          if (e.flags & ~(kBrickBlack | kBrickWhite | kBrickEmpty)) {
            return InvalidArgument(name + ": flags " + std::to_string(e.flags));
          }
          if (e.flags & (kBrickBlack | kBrickWhite)) {
            if (e.compressed_bytes != 0)
              return InvalidArgument(name + ": payload on a black/white brick");
            continue;
          }
          // What a decoder is handed: bounded here, so nothing sized from the
          // entry is allocated or read past its payload.
          if (e.codec == uint8_t(BrickCodec::kNone)
                  ? e.compressed_bytes != raw
                  : e.compressed_bytes > BrickMaxPayloadBytes(raw)) {
            return InvalidArgument(name + ": compressed_bytes " +
                                   std::to_string(e.compressed_bytes) + " for a " +
                                   BrickCodecName(BrickCodec(e.codec)) + " payload of " +
                                   std::to_string(raw) + " raw bytes");
          }
          if (e.compressed_bytes == 0 || e.offset % kBrickPayloadAlignment != 0 ||
              e.offset < h.payload_offset || e.offset > size ||
              size - e.offset < e.compressed_bytes) {
            return InvalidArgument(name + ": payload (offset " + std::to_string(e.offset) + ", " +
                                   std::to_string(e.compressed_bytes) + " bytes) outside the file");
          }
        }
      }
    }
  }
  return s;
}

const BrickEntry* BrickStore::Info(int level, int x, int y, int z) const {
  if (level < 0 || level >= level_count()) return nullptr;
  const LevelEntry& le = levels_[level];
  if (x < 0 || y < 0 || z < 0 || x >= le.grid[0] || y >= le.grid[1] || z >= le.grid[2]) {
    return nullptr;
  }
  return &entries_[le.first_brick + uint64_t(x) +
                   uint64_t(le.grid[0]) * (uint64_t(y) + uint64_t(le.grid[1]) * uint64_t(z))];
}

void BrickStore::ReleasePages(uint64_t offset, uint64_t bytes) const {
  // Payloads start on page boundaries (kBrickPayloadAlignment); the last
  // page may be shared with nothing else. MADV_DONTNEED on a read-only
  // shared file mapping only unmaps: the page cache keeps the data.
  const uint64_t end = std::min<uint64_t>(offset + bytes, map_bytes_);
  const uint64_t begin = offset & ~uint64_t(kBrickPayloadAlignment - 1);
  if (end > begin) madvise(const_cast<uint8_t*>(map_) + begin, end - begin, MADV_DONTNEED);
}

Status BrickStore::ReadBrick(int level, int x, int y, int z, std::vector<uint8_t>* out) const {
  const BrickEntry* e = Info(level, x, y, z);
  if (e == nullptr) return OutOfRange(BrickName(path_, level, x, y, z) + ": outside the grid");
  out->resize(e->raw_bytes);
  if (e->flags & (kBrickBlack | kBrickWhite)) {
    const long v = std::lround(e->mean);
    if (voxel_type() == BrickVoxelType::kU16) {
      std::fill_n(reinterpret_cast<uint16_t*>(out->data()), out->size() / 2, uint16_t(v));
    } else {
      std::fill(out->begin(), out->end(), uint8_t(v));
    }
    return OkStatus();
  }
  const uint8_t* payload = map_ + e->offset;
  if (BrickCrc32(payload, e->compressed_bytes) != e->checksum) {
    return DataLoss(BrickName(path_, level, x, y, z) + ": checksum mismatch");
  }
  Status st = DecodeBrick(BrickCodec(e->codec), payload, e->compressed_bytes, brick_edge() + 2,
                          voxel_type(), out->data(), out->size());
  ReleasePages(e->offset, e->compressed_bytes);
  if (!st.ok()) return DataLoss(BrickName(path_, level, x, y, z) + ": " + st.message());
  return OkStatus();
}

Status BrickStore::VerifyChecksums() const {
  for (uint64_t i = 0; i < header_->brick_count; ++i) {
    const BrickEntry& e = entries_[i];
    if (e.compressed_bytes == 0) continue;
    const bool ok = BrickCrc32(map_ + e.offset, e.compressed_bytes) == e.checksum;
    ReleasePages(e.offset, e.compressed_bytes);
    if (!ok) {
      return DataLoss(BrickName(path_, e.level, int(e.x), int(e.y), int(e.z)) +
                      ": checksum mismatch");
    }
  }
  return OkStatus();
}

}  // namespace cvbar
