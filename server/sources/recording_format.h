// The bytes of a recording, shared by its writer and its reader: the layout's
// constants, the per-frame encodings, little-endian put/get helpers, the CRC
// and the PNG-"Up" residual filter. The layout itself is documented in
// recording.h. Internal to cvbar_sources: only recording_writer.cc,
// recording_reader.cc and recording_format.cc include it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "server/sources/recording.h"

namespace cvbar::recording_format {

constexpr char kMagic[8] = {'C', 'V', 'B', 'R', 'E', 'C', '1', '\0'};
constexpr uint32_t kVersion = 1;
constexpr uint32_t kRecordMarker = 0x46425643;  // "CVBF" little-endian
constexpr size_t kMaxHeader = 1 << 20;
constexpr uint64_t kMaxPayload = uint64_t{1} << 31;
// Largest image side a recording may hold (a camera whose nominal size the
// header does not know, or the nominal size itself): 16384 x 16384 x 3 bytes
// is the most one frame can make the reader allocate.
constexpr int kMaxSide = 16384;
// LZ4 inflates a block by at most 255:1 (a match costs >= 1 byte per 255).
constexpr uint64_t kLz4MaxRatio = 255;

// Per-frame encodings. kZstdUp is zstd over the residuals of the PNG "Up"
// predictor (residual = pixel - the pixel a row above, mod 256): sensor noise
// leaves little for LZ77 to find, but the residuals are small numbers that
// zstd's entropy stage packs well (about 2:1 on the synthetic rig's images,
// against 1.3:1 for zstd alone and 1.0:1 for LZ4). "Up" rather than
// "Average" (5 % smaller files) because both directions vectorise.
enum Encoding : uint32_t { kRaw = 0, kLz4 = 1, kZstdUp = 2 };

// dst = the "Up" residuals of a rows x row_bytes image (the first row as is,
// every other one minus the row above it, mod 256); UpUnfilter inverts it.
void UpFilter(const uint8_t* src, size_t row_bytes, size_t rows, uint8_t* dst);
void UpUnfilter(const uint8_t* res, size_t row_bytes, size_t rows, uint8_t* dst);

inline void PutU32(std::vector<uint8_t>* b, uint32_t v) {
  for (int i = 0; i < 4; ++i) b->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
inline void PutU64(std::vector<uint8_t>* b, uint64_t v) {
  for (int i = 0; i < 8; ++i) b->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
inline void PatchU32(std::vector<uint8_t>* b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i)
    (*b)[at + static_cast<size_t>(i)] = static_cast<uint8_t>(v >> (8 * i));
}
inline uint32_t GetU32(const uint8_t* p) {
  return uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24;
}
inline uint64_t GetU64(const uint8_t* p) {
  return uint64_t{GetU32(p)} | uint64_t{GetU32(p + 4)} << 32;
}

// CRC-32 (zlib) of n bytes.
uint32_t Crc32(const uint8_t* p, size_t n);

// Bounds-checked little-endian reader over one record's payload.
class Cursor {
 public:
  Cursor(const uint8_t* p, size_t n) : p_(p), end_(p + n) {}
  bool U32(uint32_t* v) {
    if (end_ - p_ < 4) return false;
    *v = GetU32(p_);
    p_ += 4;
    return true;
  }
  bool U64(uint64_t* v) {
    if (end_ - p_ < 8) return false;
    *v = GetU64(p_);
    p_ += 8;
    return true;
  }
  bool Bytes(size_t n, const uint8_t** out) {
    if (static_cast<size_t>(end_ - p_) < n) return false;
    *out = p_;
    p_ += n;
    return true;
  }
  bool done() const { return p_ == end_; }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
};

// Why a w x h frame cannot belong to `camera`, or "" when it can: never larger
// than the header's nominal size (or kMaxSide where the header says 0).
std::string FrameSizeProblem(const RecordingCamera& camera, int w, int h);

}  // namespace cvbar::recording_format
