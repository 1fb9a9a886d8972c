// BrickStore: a volume cut into cubic bricks at several resolutions, in one
// file, for streaming a volume larger than memory (the seed's VoxelCache).
//
// Concepts
// - Level 0 is the full resolution. Level k+1 halves each axis by 2x2x2 box
//   averaging of level k (an odd last plane is paired with itself: indices
//   clamp), dims ceil(d/2), rounded to nearest. The pyramid stops at the first
//   level whose every dim is <= N (one brick).
// - A brick at (level, bx, by, bz) owns the N^3 voxels [b*N, b*N + N) of its
//   level and stores (N+2)^3: one border voxel on each side, copied from the
//   neighbouring bricks (clamped at the volume edge), so trilinear
//   interpolation inside a brick never reads a neighbour and shows no seams.
//   Voxel (u, v, w) of a brick is level voxel (bx*N-1+u, by*N-1+v, bz*N-1+w),
//   each index clamped to [0, level dim - 1]; u fastest.
// - Stats per brick: min and max over all (N+2)^3 stored voxels (what a sampler
//   can read: conservative for empty-space skipping against a transfer
//   function), mean and a 16-bin histogram over its own voxels inside the
//   volume. Black: mean < black_limit * full scale; white: mean > white_limit
//   * full scale (full scale 255 or 65535); both are stored without payload
//   (ReadBrick fills them with the rounded mean). Empty: every stored voxel 0.
//
// File format, version 1, little-endian, every offset from the file start:
//   [0, 256)        FileHeader (below; crc32 of its first 248 bytes at 248)
//   [256, ...)      level_count LevelEntry (32 bytes each)
//   index_offset    brick_count BrickEntry (128 bytes each, 64-byte aligned,
//                   mmap-able as an array), ordered by level, then z, y, x:
//                   entry = level's first_brick + bx + gx * (by + gy * bz)
//   payload_offset  the compressed payloads, each at a multiple of 4096 (so a
//                   brick is whole pages: O_DIRECT or page-granular mmap reads)
// A crc32 (zlib) of the level table and the index sits in the header; each
// payload has its own crc32 in its entry (XXH64 is not packaged for C++ here).
//
// Bad input: Open() checks every header field, every count and size against
// the file size and against what the dims imply (the grid products with
// overflow checks), and each entry's position, codec, stats and payload size,
// before anything is allocated; the fields the renderer uses as they are must
// be usable: spacing finite and > 0, ras_from_index finite with a determinant
// of magnitude >= kMinRasDeterminant (its columns are unit directions, so
// |det| <= 1: smaller means two index axes nearly coincide), window finite
// with window_low < window_high. So no check in the renderer is reachable
// from file contents. Errors are one line naming the file and the field or
// the brick:
//   "store.cvbs: header field brick_count: 1000000 does not match the dims (73 bricks)"
//   "store.cvbs: header field window_high: must be > window_low, got 40 (window_low 40)"
//   "store.cvbs: brick (level 0, 3, 4, 5): checksum mismatch"
//
//   Result<std::unique_ptr<BrickStore>> s = BrickStore::Open("head.cvbs");
//   std::vector<uint8_t> voxels;
//   Status st = (*s)->ReadBrick(0, 1, 2, 0, &voxels);  // (N+2)^3 * voxel bytes
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

enum class BrickCodec : uint8_t { kNone = 0, kLz4 = 1, kZstd = 2, kPng = 3 };
// "none", "lz4", "zstd", "png".
const char* BrickCodecName(BrickCodec codec);
// kInvalidArgument for other names.
Result<BrickCodec> ParseBrickCodec(const std::string& name);

// Voxel type of a store: 8 or 16 bits unsigned (colour is not stored).
enum class BrickVoxelType : uint32_t { kU8 = 0, kU16 = 1 };
inline int BrickVoxelBytes(BrickVoxelType t) { return t == BrickVoxelType::kU16 ? 2 : 1; }

inline constexpr char kBrickStoreMagic[4] = {'C', 'V', 'B', 'S'};
inline constexpr uint32_t kBrickStoreVersion = 1;
inline constexpr uint32_t kBrickPayloadAlignment = 4096;
inline constexpr int kBrickHistogramBins = 16;

// On-disk header, exactly 256 bytes.
struct FileHeader {
  char magic[4];                   // "CVBS"
  uint32_t version;                // 1
  uint32_t header_bytes;           // 256
  uint32_t voxel_type;             // BrickVoxelType
  int32_t dims[3];                 // level 0, voxels
  uint32_t brick_edge;             // N, a power of 2 in [8, 512]
  uint32_t border;                 // 1
  uint32_t level_count;            // >= 1
  double spacing_m[3];             // level 0 voxel size, metres
  double ras_from_index[9];        // row-major, as Volume::ras_from_index
  double window_low, window_high;  // data values mapped to 0 and full scale
  uint32_t anatomical;             // 1 when ras_from_index came from the file
  uint32_t entry_bytes;            // 128 (sizeof(BrickEntry))
  uint64_t brick_count;            // sum over levels of the grid products
  uint64_t index_offset;           // 64-byte aligned
  uint64_t payload_offset;         // 4096-byte aligned
  uint64_t file_bytes;             // the whole file
  float black_limit, white_limit;  // fractions of full scale used when written
  uint32_t payload_alignment;      // 4096
  uint32_t index_crc;              // crc32 of level table + index
  uint8_t reserved[40];
  uint32_t header_crc;  // crc32 of bytes [0, 248) (then 4 bytes of padding)
};
static_assert(sizeof(FileHeader) == 256);

struct LevelEntry {
  int32_t dims[3];       // voxels at this level
  int32_t grid[3];       // bricks: ceil(dims / N)
  uint64_t first_brick;  // index of its first BrickEntry
};
static_assert(sizeof(LevelEntry) == 32);

enum BrickFlags : uint8_t { kBrickBlack = 1, kBrickWhite = 2, kBrickEmpty = 4 };

struct BrickEntry {
  uint64_t offset;            // payload start (0 without payload)
  uint32_t compressed_bytes;  // payload bytes (0 without payload)
  uint32_t raw_bytes;         // (N+2)^3 * voxel bytes
  uint32_t x, y, z;           // brick coordinates in its level's grid
  uint32_t checksum;          // crc32 of the payload bytes
  uint8_t level;
  uint8_t codec;  // BrickCodec
  uint8_t flags;  // BrickFlags
  uint8_t reserved0;
  uint16_t min, max;  // stored voxels, voxel units
  float mean;         // own voxels, voxel units
  uint32_t reserved1;
  uint32_t histogram[kBrickHistogramBins];  // own voxels, bins of full scale / 16
  uint8_t reserved2[16];
};
static_assert(sizeof(BrickEntry) == 128);

// The volume frame of a header (or of a writer's source), as Open checks it:
// spacing_m[3], ras_from_index[9], window; kInvalidArgument naming the
// field, "window_high: must be > window_low, got 3 (window_low 3)".
inline constexpr double kMinRasDeterminant = 1e-6;
Status CheckBrickVolumeFrame(const double spacing_m[3], const double ras_from_index[9],
                             double window_low, double window_high);

// The most bytes a payload of raw_bytes may take in any codec: lz4 and zstd
// stay within raw + raw/255 + 64, PNG within (1 + 1/(N+2)) * raw plus its
// chunks; Open refuses larger compressed_bytes (and kNone must equal raw).
inline uint64_t BrickMaxPayloadBytes(uint64_t raw_bytes) { return 2 * raw_bytes + 4096; }

// Brick codecs. Encode appends the compressed bytes of `raw` to *out;
// zstd_level applies to zstd only. Decode writes exactly raw_bytes into out
// (kDataLoss naming nothing: the caller adds the brick). PNG stores the brick
// as a grey image (N+2) wide and (N+2)^2 tall, 8 or 16 bits; Decode checks
// its IHDR (size, grey, bit depth) before the decoder allocates anything.
Status EncodeBrick(BrickCodec codec, const uint8_t* raw, size_t raw_bytes, int edge_with_border,
                   BrickVoxelType type, int zstd_level, std::vector<uint8_t>* out);
Status DecodeBrick(BrickCodec codec, const uint8_t* data, size_t bytes, int edge_with_border,
                   BrickVoxelType type, uint8_t* out, size_t raw_bytes);

// Read side: mmaps a store, validates it, decodes bricks. All const methods
// are safe to call from several threads at once.
class BrickStore {
 public:
  ~BrickStore();
  BrickStore(const BrickStore&) = delete;
  BrickStore& operator=(const BrickStore&) = delete;

  // kNotFound (cannot open), kInvalidArgument (not a store, bad field),
  // kDataLoss (truncated, header or index checksum mismatch).
  static Result<std::unique_ptr<BrickStore>> Open(const std::string& path);

  const FileHeader& header() const { return *header_; }
  const std::string& path() const { return path_; }
  BrickVoxelType voxel_type() const { return BrickVoxelType(header_->voxel_type); }
  int brick_edge() const { return int(header_->brick_edge); }
  int level_count() const { return int(header_->level_count); }
  std::array<int, 3> dims() const { return {header_->dims[0], header_->dims[1], header_->dims[2]}; }
  const LevelEntry& level(int l) const { return levels_[l]; }
  uint64_t brick_count() const { return header_->brick_count; }
  // (N+2)^3 * voxel bytes.
  size_t brick_raw_bytes() const;

  // The entry of a brick (stats, flags); nullptr when out of range.
  const BrickEntry* Info(int level, int x, int y, int z) const;
  const BrickEntry& entry(uint64_t i) const { return entries_[i]; }

  // Decodes one brick into *out (resized to brick_raw_bytes()). kOutOfRange
  // for a brick outside the grid, kDataLoss "FILE: brick (level L, X, Y, Z):
  // checksum mismatch" or a decoder error naming the brick. Black and white
  // bricks come back filled with their rounded mean.
  Status ReadBrick(int level, int x, int y, int z, std::vector<uint8_t>* out) const;
  // Checks every payload's checksum (not decoding); the first bad brick named.
  Status VerifyChecksums() const;

 private:
  BrickStore() = default;
  // Drops a payload's pages from this process's mapping once read, so the
  // resident set holds decoded bricks (the cache's budget), not the file.
  void ReleasePages(uint64_t offset, uint64_t bytes) const;
  std::string path_;
  int fd_ = -1;
  const uint8_t* map_ = nullptr;
  size_t map_bytes_ = 0;
  const FileHeader* header_ = nullptr;
  const LevelEntry* levels_ = nullptr;
  const BrickEntry* entries_ = nullptr;
};

// Sub-blocks of a brick for empty-space skipping inside it: B = max(1, N/8)
// blocks per axis, each (N/B)^3 of the brick's own voxels.
inline int BrickBlocksPerAxis(int edge) { return edge >= 8 ? edge / 8 : 1; }
// Per block (x fastest), [min, max] over its own voxels and a one-voxel
// margin (what trilinear samples inside the block read), voxel units: 2 B^3
// values, min first. voxels: a decoded brick, (N+2)^3 with its border.
void BrickBlockRanges(const uint8_t* voxels, int edge, BrickVoxelType type,
                      std::vector<uint16_t>* out);

// zlib's crc32 of `bytes`, continuing crc_so_far (0 to start).
uint32_t BrickCrc32(const void* data, size_t bytes, uint32_t crc_so_far = 0);

// Voxel dims of each pyramid level for level-0 dims and edge N (level 0
// first, the last fits one brick), as the writer makes them and Open() checks.
std::vector<std::array<int, 3>> BrickLevelDims(std::array<int, 3> dims, int edge);

// "FILE: brick (level L, X, Y, Z)".
std::string BrickName(const std::string& path, int level, int x, int y, int z);

}  // namespace cvbar
