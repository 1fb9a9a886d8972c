// The brick writer's inside (brick_writer.cc, brick_pyramid.cc), on a private
// surface of its own (cvbar_brick_writer_impl), so users of cvbar_brick never
// see it: the output file being written, the accounting of the writer's
// buffers, the progress line, and WriteLevels, which streams a source's
// slices through the downsampling pyramid and writes every level's bricks.
//
// WriteLevels<T> (T = uint8_t or uint16_t, the source's voxel type): level k
// keeps the N+2 slices its current row of bricks needs; every finished row is
// cut into (N+2)^3 bricks (border voxels clamped at the volume edge), their
// stats and flags computed, their payloads encoded and written at the next
// 4 KiB boundary, their entries written to their slot of the index; each pair
// of slices is box-averaged into a slice of level k+1 at once.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/brick/slice_source.h"
#include "server/base/status.h"

namespace cvbar {
namespace brick_internal {

inline uint64_t AlignUp(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

// Writes all `bytes` at `at` (retrying short writes and EINTR); kDataLoss
// "PATH: write: ..." otherwise.
Status PWriteAll(int fd, const void* data, size_t bytes, uint64_t at, const std::string& path);

// The writer's own buffers, counted so the peak can be reported and tested.
struct Accounting {
  size_t now = 0, peak = 0;
  void Add(size_t b) { peak = std::max(peak, now += b); }
  void Sub(size_t b) { now -= b; }
};

// The output file and what every level shares.
struct Output {
  std::string path;  // the temporary being written
  std::string name;  // the output path, for messages
  int fd = -1;
  uint64_t index_offset = 0, payload_end = 0;
  std::vector<LevelEntry> levels;
  BrickWriterOptions options;
  BrickVoxelType type = BrickVoxelType::kU8;
  BrickWriteStats* stats = nullptr;
  Accounting* acct = nullptr;
  std::vector<uint8_t> compressed;  // scratch, reused
};

// "\rcvbar-brick:  42% 180.3 MB/s, 12 s left" at most 5 times a second.
class Progress {
 public:
  Progress(bool on, uint64_t total) : on_(on), total_(total), start_(Clock::now()) {}
  void Update(uint64_t done, bool last = false) {
    if (!on_) return;
    const auto now = Clock::now();
    if (!last && now - shown_ < std::chrono::milliseconds(200)) return;
    shown_ = now;
    const double s = std::chrono::duration<double>(now - start_).count();
    const double rate = s > 0 ? done / s : 0;
    const double left = rate > 0 ? (total_ - done) / rate : 0;
    std::fprintf(stderr, "\rcvbar-brick: %3d%% %7.1f MB/s, %.0f s left   ",
                 int(total_ ? 100 * done / total_ : 100), rate / 1e6, left);
    if (last) std::fprintf(stderr, "\n");
  }
  double Seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  using Clock = std::chrono::steady_clock;
  bool on_;
  uint64_t total_;
  Clock::time_point start_, shown_{};
};

// Reads every slice of `source` in z order and writes every level's bricks
// and index entries to out.fd; out.levels, index_offset and payload_end set.
template <typename T>
Status WriteLevels(SliceSource& source, Output& out, Progress& progress);

}  // namespace brick_internal
}  // namespace cvbar
