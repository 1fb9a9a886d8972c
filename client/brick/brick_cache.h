// BrickCache: the RAM tier of the VoxelCache. Worker threads read bricks
// from a BrickStore (the disk tier: an mmap of the store file), decode them
// and keep them in RAM under a byte budget, most wanted first.
//
// Concepts
// - A brick is named by its BrickId: its index in the store's entry array
//   (level-major, then z, y, x; BrickStore::entry(id)).
// - The renderer's scheduler says once per frame which bricks it wants, in
//   priority order (Request). Workers take the most wanted brick that is not
//   in RAM, read and decode it, and publish it; the render thread never waits
//   for I/O: it asks Get() and draws a coarser level when the answer is null.
// - Budget: the decoded bytes in RAM ((N+2)^3 * voxel bytes per brick) never
//   exceed ram_budget_bytes. To make room a worker evicts the brick used
//   least recently (Get() or Request() counts as a use; not the load time),
//   never one that is wanted ahead of the brick it is loading; when nothing
//   can go, it waits for the next Request().
// - The coarsest level is pinned: loaded by Create() and never evicted, so
//   every part of the volume always has some resident brick.
// - Black, white and empty bricks have no payload (their flags and mean say
//   everything): requests for them are ignored, Get() returns null.
// - A brick that fails (checksum mismatch, decode error) is reported once
//   through TakeFailures() (the Status names the brick) and never retried;
//   the renderer keeps drawing its coarser level.
//
// Thread-safety: every method may be called from any thread.
//
//   auto store = std::shared_ptr<const BrickStore>(BrickStore::Open("big.cvbs").value());
//   Result<std::unique_ptr<BrickCache>> cache =
//       BrickCache::Create(store, {.ram_budget_bytes = 512 << 20});
//   (*cache)->Request({{id, BrickPriority::kVisible, 3.5f}, ...});  // per frame
//   std::shared_ptr<const BrickData> b = (*cache)->Get(id);        // null: not yet
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "client/brick/brick_store.h"
#include "server/base/status.h"

namespace cvbar {

using BrickId = uint32_t;

// The scheduler's priority tiers, most urgent first: bricks rays need now,
// bricks they will probably need soon, bricks used recently (kept if there
// is room).
enum class BrickPriority : uint8_t { kVisible = 0, kPrefetch = 1, kRecent = 2 };

struct BrickRequest {
  BrickId id = 0;
  BrickPriority tier = BrickPriority::kVisible;
  float score = 0;  // within a tier, larger first (e.g. screen-space error)
};

// One decoded brick: (N+2)^3 voxels (u fastest), immutable once published.
struct BrickData {
  BrickId id = 0;
  std::vector<uint8_t> voxels;
  // BrickBlockRanges of the voxels: the renderer's skipping inside a brick.
  std::vector<uint16_t> block_ranges;
};

struct BrickCacheOptions {
  size_t ram_budget_bytes = size_t(512) << 20;
  int workers = 2;  // decode threads, [1, 64]
  // Names the field: ram_budget_bytes > 0, workers in range.
  Status Check() const;
};

struct BrickCacheStats {
  size_t ram_bytes = 0;       // decoded bytes resident now (<= budget)
  size_t ram_peak_bytes = 0;  // the most ever resident or reserved for a decode
  size_t ram_budget_bytes = 0;
  uint64_t ram_bricks = 0;      // bricks resident now
  uint64_t wanted = 0;          // bricks in the last Request() with payload
  uint64_t wanted_missing = 0;  // of those, not in RAM (yet)
  uint64_t loaded = 0;          // bricks decoded since Create()
  uint64_t evicted = 0;         // bricks evicted since Create()
  uint64_t failed = 0;          // bricks that failed (never retried)
  uint64_t read_bytes = 0;      // compressed bytes read from the store
  uint64_t decoded_bytes = 0;   // raw bytes produced
  double decode_seconds = 0;    // worker time reading + decoding, summed over workers
  // decoded_bytes / decode_seconds in MB/s (0 before the first brick).
  double decode_mb_per_s() const;
};

class BrickCache {
 public:
  // Starts the workers and loads the coarsest level (pinned). kResourceExhausted
  // "ram budget B bytes is smaller than the coarsest level (C bytes needed)"
  // when it does not fit; a failure in the coarsest level is returned as is.
  static Result<std::unique_ptr<BrickCache>> Create(std::shared_ptr<const BrickStore> store,
                                                    const BrickCacheOptions& options);
  ~BrickCache();  // stops and joins the workers
  BrickCache(const BrickCache&) = delete;
  BrickCache& operator=(const BrickCache&) = delete;

  // RAM one resident brick takes (what the budget counts): its (N+2)^3
  // voxels and its block ranges.
  static size_t BrickBytes(const BrickStore& store);

  const BrickStore& store() const;
  // Replaces the wanted list; need not be sorted (the cache orders it by
  // tier, then score). Never blocks on I/O.
  void Request(std::vector<BrickRequest> wanted);
  // The brick when it is in RAM, else null; counts as a use.
  std::shared_ptr<const BrickData> Get(BrickId id);
  bool resident(BrickId id) const;
  // Appends the bricks published since the last call (for the GPU uploader).
  void TakeArrivals(std::vector<BrickId>* out);
  // The bricks that failed since the last call, each once.
  std::vector<Status> TakeFailures();
  bool failed(BrickId id) const;
  BrickCacheStats stats() const;
  // Blocks until every wanted brick that fits is resident or failed (tests,
  // benchmarks); false when timeout_s passes first.
  bool WaitIdle(double timeout_s);

 private:
  struct Impl;
  explicit BrickCache(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cvbar
