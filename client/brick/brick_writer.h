// The brick store writer: a volume, read slice by slice in z order, becomes a
// BrickStore file (format in brick_store.h) with bounded memory.
//
// Streaming: each level keeps only the slices its current row of bricks needs
// (N+2: the row and its two border planes) plus, for the next coarser level,
// the pair of slices it is averaging; every two slices of level k make one
// slice of level k+1, pushed down at once. So the writer holds about
// (N+2) * dx * dy * voxel bytes * 4/3 whatever the depth of the volume, and a
// volume larger than RAM is bricked from a raw file or the procedural
// generator. Payloads go to the file in the order they are made (each at a
// 4 KiB boundary), entries straight to their slot in the preallocated index.
// The file is written under a temporary name "OUT.tmp.<16 hex>", read back
// with BrickStore::Open and every checksum checked, then renamed over the
// output and the folder fsynced (the rename is durable, as WriteFileAtomic's).
// The temporary never outlives the write: every error and a failed
// allocation (std::bad_alloc, which becomes kResourceExhausted) remove it,
// and so do SIGINT, SIGTERM and SIGHUP once InstallBrickSignalCleanup() ran.
//
//   std::unique_ptr<SliceSource> src = MakeProceduralSource(256);
//   Result<BrickWriteStats> st = WriteBrickStore(*src, "p.cvbs", {});
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "client/brick/brick_store.h"
#include "client/brick/slice_source.h"
#include "server/base/status.h"

namespace cvbar {

struct BrickWriterOptions {
  int brick_edge = 64;                  // N, a power of 2 in [4, 512] (why: scripts/PERFORMANCE.md)
  BrickCodec codec = BrickCodec::kLz4;  // per-brick compression
  int zstd_level = 3;                   // 1..19, zstd only
  double black = 0.01;                  // mean below this fraction of full scale: black
  double white = 0.99;                  // mean above this fraction of full scale: white
  bool progress = false;                // the one-line progress bar on stderr
  // Names the field: brick_edge, zstd_level, black, white (0 <= black <= white <= 1).
  Status Check() const;
};

struct BrickWriteStats {
  std::vector<int64_t> bricks_per_level;
  int64_t black = 0, white = 0, empty = 0;  // empty bricks are also black
  uint64_t raw_bytes = 0;                   // (N+2)^3 * voxel bytes of every brick with payload
  uint64_t payload_bytes = 0;               // their compressed bytes
  uint64_t file_bytes = 0;
  uint64_t input_bytes = 0;      // level 0 voxels read
  size_t peak_buffer_bytes = 0;  // the writer's own buffers at their largest
  double seconds = 0;
  // "bricks per level 64 8 1, black 20, white 3, ratio 3.1 (raw 12.0 MB -> 3.9 MB), 0.4 s"
  std::string Summary() const;
};

// Writes the store (above). Errors name the output file, or the source:
// kInvalidArgument for a frame Open() would refuse ("SRC: window_high: must be
// > window_low, ..."), checked before anything is created; kResourceExhausted
// "OUT: out of memory (...); not written" when an allocation fails.
Result<BrickWriteStats> WriteBrickStore(SliceSource& source, const std::string& path,
                                        const BrickWriterOptions& options);

// For a program that writes one store at a time (cvbar-brick): from now on
// SIGINT, SIGTERM and SIGHUP remove the temporary of the write in progress,
// print "<prefix>OUT: interrupted, not written", then end the process by the
// signal's default action (a shell sees 128 + signal). The handler is
// async-signal-safe (unlink, write, signal, raise on a path prepared before
// the temporary was created); a signal the process inherited as ignored
// (nohup) stays ignored; a second concurrent write is not covered.
// Call it from main before any write (idempotent, not thread-safe); kInternal
// if sigaction fails.
Status InstallBrickSignalCleanup(const std::string& prefix);

}  // namespace cvbar
