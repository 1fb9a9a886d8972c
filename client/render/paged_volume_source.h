// PagedVolumeSource: a VoxelCache brick store (client/brick/brick_store.h)
// as a VolumeSource: disk -> RAM (BrickCache, worker threads) -> GPU
// (BrickPool, below), planned per frame by the BrickScheduler.
//
// Concepts
// - BrickPool, the GPU tier: one 3D texture atlas (R8_UNORM, R16_UNORM for
//   u16 stores) of equal slots of (N+2)^3 texels in a 3D grid sized from the
//   GPU budget, and a page table (one uint per brick, indexed by BrickId =
//   the store's entry index; a storage buffer, read once per level-0 brick
//   cell per ray, so its load cost does not matter). Entries:
//     0                          not resident: the ray falls back a level, records a miss
//     kPageResident | slot       in the atlas
//     kPageConstant | value      white brick: drawn as its mean without a texture
//     kPageSkip                  black, or invisible under the transfer function
//     kPageFailed                unreadable (checksum): the coarser level is drawn
//   Slots are given back by last use (a brick is used when the scheduler
//   wants it for the view; a prefetched brick only takes a slot unused for
//   30 frames); the coarsest level is pinned. Per slot, one bit per 8^3
//   block that the transfer function shows (from the ranges the cache
//   computes at decode), so rays leap hidden blocks inside a brick. Uploads go through a
//   host-visible staging ring and vkCmdCopyBufferToImage into the slot, in
//   the pool's own command buffer, submitted before the frame on the same
//   queue and ended by a transfer -> compute barrier. The atlas stays in
//   SHADER_READ_ONLY_OPTIMAL (its descriptor's layout) between frames; the
//   copies run in TRANSFER_DST_OPTIMAL between two layout barriers. A slot is never
//   rewritten while a frame reads it: VolumeRenderer waits on each frame's
//   fence before the next PrepareFrame.
// - Misses: the ray marcher ORs one bit per brick it wanted and did not find
//   into a host-visible buffer; PrepareFrame reads and clears it (the frame
//   is done) and passes those bricks to the scheduler as visible.
// - Budgets (never exceeded): RAM (BrickCache), GPU (atlas + page table +
//   miss bits + empty-space grid + block bits), upload bytes and milliseconds per frame
//   (ms at the measured host staging bandwidth; at least one brick a frame).
//
//   auto store = std::shared_ptr<const BrickStore>(BrickStore::Open("big.cvbs").value());
//   Result<std::unique_ptr<PagedVolumeSource>> src =
//       PagedVolumeSource::Create(device, store, {.gpu_budget_bytes = 256 << 20});
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/brick/brick_cache.h"
#include "client/brick/brick_scheduler.h"
#include "client/brick/brick_store.h"
#include "client/gpu/vulkan_buffer.h"
#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_image.h"
#include "client/gpu/vulkan_sampler.h"
#include "client/render/volume_source.h"
#include "client/volume/volume.h"

namespace cvbar {

inline constexpr uint32_t kPageMissing = 0;
inline constexpr uint32_t kPageResident = 0x80000000u;  // | slot (bits 0..23)
inline constexpr uint32_t kPageConstant = 0x40000000u;  // | value (bits 0..15, voxel units)
inline constexpr uint32_t kPageSkip = 0x20000000u;
inline constexpr uint32_t kPageFailed = 0x10000000u;
inline constexpr int kMaxPagedLevels = 16;  // the shader's per-level uniform array

struct PagedVolumeOptions {
  size_t ram_budget_bytes = size_t(512) << 20;
  // 0: half the device-local heap's budget from VK_EXT_memory_budget on a
  // GPU that has it, else 256 MiB. A configured value always wins.
  size_t gpu_budget_bytes = 0;
  size_t upload_budget_bytes = size_t(32) << 20;  // per frame, also the staging ring
  double upload_budget_ms = 4;                    // per frame at the measured bandwidth
  double pixel_error = 1.0;                       // voxel footprint allowed, pixels
  int workers = 2;                                // decode threads
  // Raise the pixel error until the visible bricks fit 3/4 of the smaller
  // tier (BrickSchedulerOptions::max_visible_bricks), so a view that needs
  // more than the budgets hold settles at a coarser level instead of
  // evicting what it draws. Off: rays keep asking for pixel_error's levels
  // and draw coarser ones where those do not fit.
  bool fit_budget = true;
  // Names the field: budgets > 0, upload_budget_ms > 0, pixel_error > 0.
  Status Check() const;
};

// The GPU tier (above). Not thread-safe: the render thread owns it.
class BrickPool {
 public:
  // kResourceExhausted "--gpu-budget: 1.0 MiB is smaller than the coarsest
  // level (4.3 MiB needed)"; staging_bytes must hold one brick.
  static Result<std::unique_ptr<BrickPool>> Create(const VulkanDevice& device,
                                                   const BrickStore& store, size_t gpu_budget_bytes,
                                                   size_t staging_bytes);
  ~BrickPool();
  BrickPool(const BrickPool&) = delete;
  BrickPool& operator=(const BrickPool&) = delete;

  // GPU bytes the fixed parts (table, misses, grid) and one slot take.
  static size_t FixedBytes(const BrickStore& store);
  static size_t SlotBytes(const BrickStore& store);

  // Waits for the last upload, then reads the last frame's misses into
  // *misses (cleared first) and clears the bits.
  Status BeginFrame(std::vector<BrickId>* misses);
  bool resident(BrickId id) const { return slot_of_[id] >= 0; }
  // Marks a use in `frame` (keeps the slot from eviction this frame).
  void Touch(BrickId id, uint64_t frame);
  // Queues one brick's voxels ((N+2)^3 * voxel bytes) into a slot: a free
  // one, else the one used least recently, if that was before
  // `evict_before` (not pinned); `frame` is the new brick's use. false when
  // the staging ring or the pool has no room now.
  // ranges: the brick's BrickBlockRanges, which give the slot's block
  // occupancy bits under the transfer function.
  bool Stage(BrickId id, const uint8_t* voxels, const std::vector<uint16_t>& ranges, bool pin,
             uint64_t frame, uint64_t evict_before);
  // The transfer function's and the store's fixed entries (skip, constant);
  // rewrites the empty-space grid. Set-up path (waits).
  Status SetTransferFunction(const TransferFunction& tf);
  void MarkFailed(BrickId id);
  // Records and submits the staged copies and page-table changes.
  Status Submit();

  void FillBindings(VolumeBindings* b) const;
  size_t gpu_bytes() const { return gpu_bytes_; }  // what the budget counts
  size_t staging_bytes() const { return staging_.size(); }
  int slot_count() const { return int(slots_.size()); }
  int used_slots() const { return used_slots_; }
  size_t payload_bricks() const { return payload_bricks_; }  // bricks with voxels
  size_t staged_bytes() const { return staged_bytes_; }      // since the last Submit
  uint32_t entry(BrickId id) const { return table_[id]; }
  double occupied_fraction() const { return occupied_fraction_; }

 private:
  explicit BrickPool(const VulkanDevice& device, const BrickStore& store)
      : device_(device), store_(store) {}
  uint32_t Entry(BrickId id) const;
  // Writes slot s's occupancy words from its block ranges and tf_prefix_.
  void WriteOccupancy(int s);
  void SetEntry(BrickId id);
  void Unlink(int slot);
  void PushBack(int slot);
  const VulkanDevice& device_;
  const BrickStore& store_;
  int edge_ = 0;  // N + 2
  size_t slot_bytes_ = 0;
  std::array<int, 3> slot_grid_ = {1, 1, 1};
  VulkanImage atlas_;
  VulkanImage distance_;
  VulkanSampler linear_, nearest_;
  VulkanBuffer table_gpu_, misses_, params_, staging_;
  // Empty-space skipping inside resident bricks: per slot, one bit per
  // block (BrickBlocksPerAxis^3) that the transfer function shows, in a
  // host-visible storage buffer written between frames; the ranges behind
  // them, kept to redo the bits when the transfer function changes.
  int blocks_ = 1, block_words_ = 1;
  VulkanBuffer occupancy_;
  std::vector<uint16_t> slot_ranges_;
  std::array<int, 257> tf_prefix_{};  // entries 0..i-1 with alpha > 0
  bool occupancy_dirty_ = false;
  std::vector<uint32_t> table_;   // host mirror
  std::vector<uint32_t> fixed_;   // per brick: skip / constant / failed, else 0
  std::vector<int32_t> slot_of_;  // per brick: its slot or -1
  struct Slot {
    int64_t brick = -1;
    uint64_t last_use = 0;
    bool pinned = false;
    int prev = -1, next = -1;  // LRU list of unpinned used slots, oldest first
  };
  std::vector<Slot> slots_;
  std::vector<int> free_;
  int lru_head_ = -1, lru_tail_ = -1;
  int used_slots_ = 0;
  size_t payload_bricks_ = 0;
  std::vector<VkBufferImageCopy> copies_;
  std::vector<uint32_t> dirty_;  // brick ids whose entry changed
  std::vector<uint8_t> dirty_flag_;
  std::vector<VkBufferCopy> table_copies_;
  size_t staged_bytes_ = 0;
  size_t gpu_bytes_ = 0;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  bool pending_ = false;
  std::array<float, 6> occupied_box_ = {0, 0, 0, 1, 1, 1};
  double occupied_fraction_ = 1;
  std::array<int, 3> grid0_ = {1, 1, 1};
};

struct PagedVolumeStats {
  uint64_t frames = 0;
  uint64_t requested = 0;        // bricks the last plan asked for
  uint64_t visible_missing = 0;  // of its visible ones, not on the GPU yet
  uint64_t ram_bricks = 0, ram_bytes = 0, ram_peak_bytes = 0, ram_budget_bytes = 0;
  uint64_t gpu_bricks = 0, gpu_slots = 0, gpu_bytes = 0, gpu_budget_bytes = 0;
  uint64_t uploaded_bytes_last = 0, uploaded_bytes_total = 0, uploaded_bricks_total = 0;
  uint64_t upload_peak_bytes = 0;  // the most one frame uploaded
  uint64_t misses_last = 0, misses_total = 0;
  uint64_t failed = 0;
  double decode_mb_per_s = 0;
  double upload_mb_per_s = 0;  // measured host staging bandwidth
  // The pixel error the last plan could afford (> the option when the view
  // needed more bricks than the budgets hold).
  double pixel_error = 0;
  // The frame from which on no visible brick was missing (-1: one is missing now).
  int64_t complete_since = -1;
  // "requested 120, resident RAM 300 / GPU 250 bricks, uploaded 2.1 MB/frame, misses 3/frame,
  //  decode 900 MB/s, complete since frame 12"
  std::string Summary() const;
};

class PagedVolumeSource : public VolumeSource {
 public:
  // Starts the cache (loads the coarsest level), sizes the pool and uploads
  // the coarsest level. Errors: the options' Check(), the cache's, the pool's.
  static Result<std::unique_ptr<PagedVolumeSource>> Create(const VulkanDevice& device,
                                                           std::shared_ptr<const BrickStore> store,
                                                           const PagedVolumeOptions& options);
  ~PagedVolumeSource() override;

  const VolumeInfo& info() const override { return info_; }
  Status SetTransferFunction(const TransferFunction& tf) override;
  // Reads the last frame's misses, plans, requests, uploads within budget.
  Status PrepareFrame(const StereoFrame& frame, const SceneState& scene, int pixel_stride) override;
  VolumeBindings bindings() const override;
  double occupied_fraction() const override { return pool_->occupied_fraction(); }

  PagedVolumeStats stats() const;
  // Failures since the last call (each names the brick), once each.
  std::vector<Status> TakeFailures();
  const BrickPool& pool() const { return *pool_; }
  BrickCache& cache() { return *cache_; }
  const BrickStore& store() const { return *store_; }

 private:
  explicit PagedVolumeSource(std::shared_ptr<const BrickStore> store) : store_(std::move(store)) {}
  // The option, or the larger error the scheduler settled on to fit the budgets.
  double PixelError() const {
    return std::max(options_.pixel_error, scheduler_->effective_pixel_error());
  }
  std::shared_ptr<const BrickStore> store_;
  PagedVolumeOptions options_;
  VolumeInfo info_;
  std::unique_ptr<BrickCache> cache_;
  std::unique_ptr<BrickScheduler> scheduler_;
  std::unique_ptr<BrickPool> pool_;
  std::vector<BrickId> misses_;
  std::vector<BrickRequest> requests_, order_;
  std::vector<Status> failures_;
  PagedVolumeStats stats_;
  double upload_bytes_per_ms_ = 0;  // measured, 0 before the first upload
};

// One level of a store as a Volume (for ChooseLook and tests): its dims,
// spacing scaled by 2^level, the store's window and orientation. Errors are
// ReadBrick's (naming the brick).
Result<Volume> ReadLevel(const BrickStore& store, int level);
// The finest level of at most max_voxels (else the coarsest): what the look
// (ChooseLook's histogram) is taken from. Its background heuristic needs
// full resolution: Colin27's window is 62..120 from level 0 (as unbricked),
// 10..119 from level 1 and 11..118 from the coarsest.
Result<Volume> ReadLookLevel(const BrickStore& store, size_t max_voxels = size_t(64) << 20);
// True when `path` ends in .cvbs or starts with the store's magic.
bool IsBrickStorePath(const std::string& path);

}  // namespace cvbar
