#include "client/render/paged_volume_source.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "client/gpu/vulkan_check.h"
#include "client/render/render_stage.h"
#include "client/volume/occupancy_grid.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

// std140 mirror of dvr.comp's Paged block.
struct alignas(16) PagedParams {
  int32_t slots[4];                   // xyz slots per atlas axis, w: N
  float atlas_inv[4];                 // xyz: 1 / atlas texels, w: 1 / full scale
  float dims0[4];                     // level-0 dims
  int32_t level[kMaxPagedLevels][4];  // grid xyz, first BrickId
  int32_t blocks[4];                  // x: blocks per axis, y: block edge, z: words per slot
};

// Occupancy words per slot: one bit per block.
size_t BlockWords(const BrickStore& store) {
  const size_t b = size_t(BrickBlocksPerAxis(store.brick_edge()));
  return (b * b * b + 31) / 32;
}

constexpr size_t kStagingAlign = 256;  // >= every optimalBufferCopyOffsetAlignment seen

// "4.3 MiB", or "5.7 KiB" below 1 MiB (so a small need is not "0.0 MiB").
std::string MiB(size_t bytes) {
  char text[32];
  if (bytes < (size_t(1) << 20)) {
    std::snprintf(text, sizeof text, "%.1f KiB", bytes / 1024.0);
  } else {
    std::snprintf(text, sizeof text, "%.1f MiB", bytes / 1048576.0);
  }
  return text;
}

bool HasPayload(const BrickEntry& e) { return (e.flags & (kBrickBlack | kBrickWhite)) == 0; }

// Bricks with voxels to upload: the most slots a pool can use.
size_t PayloadBricks(const BrickStore& store) {
  size_t n = 0;
  for (uint64_t i = 0; i < store.brick_count(); ++i) n += HasPayload(store.entry(i));
  return n;
}

// Half the budget of the largest device-local heap (VK_EXT_memory_budget);
// 0 without the extension or on a CPU device (its "heap" is system RAM).
size_t DeviceBudgetBytes(const VulkanDevice& device) {
  if (device.is_cpu()) return 0;
  uint32_t n = 0;
  vkEnumerateDeviceExtensionProperties(device.physical(), nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  vkEnumerateDeviceExtensionProperties(device.physical(), nullptr, &n, ext.data());
  const bool has = std::any_of(ext.begin(), ext.end(), [](const VkExtensionProperties& e) {
    return std::strcmp(e.extensionName, VK_EXT_MEMORY_BUDGET_EXTENSION_NAME) == 0;
  });
  if (!has) return 0;
  VkPhysicalDeviceMemoryBudgetPropertiesEXT budget{};
  budget.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MEMORY_BUDGET_PROPERTIES_EXT;
  VkPhysicalDeviceMemoryProperties2 props{};
  props.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MEMORY_PROPERTIES_2;
  props.pNext = &budget;
  vkGetPhysicalDeviceMemoryProperties2(device.physical(), &props);
  VkDeviceSize best = 0;
  for (uint32_t h = 0; h < props.memoryProperties.memoryHeapCount; ++h)
    if (props.memoryProperties.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
      best = std::max(best, budget.heapBudget[h]);
  return size_t(best / 2);
}

}  // namespace

Status PagedVolumeOptions::Check() const {
  if (ram_budget_bytes == 0) return InvalidArgument("--ram-budget: must be > 0");
  if (upload_budget_bytes == 0) return InvalidArgument("--upload-budget: must be > 0");
  if (!(upload_budget_ms > 0)) return InvalidArgument("upload_budget_ms: must be > 0");
  if (!(pixel_error > 0)) return InvalidArgument("pixel_error: must be > 0");
  if (workers < 1 || workers > 64) return InvalidArgument("workers: must be in [1, 64]");
  return OkStatus();
}

// ---------------------------------------------------------------- BrickPool

size_t BrickPool::SlotBytes(const BrickStore& store) { return store.brick_raw_bytes(); }

size_t BrickPool::FixedBytes(const BrickStore& store) {
  const LevelEntry& l0 = store.level(0);
  const size_t grid = size_t(l0.grid[0]) * l0.grid[1] * l0.grid[2];
  // The occupancy bits are sized for the slots, and never more slots than
  // payload bricks are made: counted here for every payload brick.
  return store.brick_count() * 4 + ((store.brick_count() + 31) / 32) * 4 + grid +
         sizeof(PagedParams) + PayloadBricks(store) * BlockWords(store) * 4;
}

Result<std::unique_ptr<BrickPool>> BrickPool::Create(const VulkanDevice& device,
                                                     const BrickStore& store,
                                                     size_t gpu_budget_bytes,
                                                     size_t staging_bytes) {
  const int levels = store.level_count();
  if (levels > kMaxPagedLevels) {
    return InvalidArgument(store.path() + ": level_count: " + std::to_string(levels) +
                           " levels, the ray marcher takes at most " +
                           std::to_string(kMaxPagedLevels));
  }
  std::unique_ptr<BrickPool> p(new BrickPool(device, store));
  p->edge_ = store.brick_edge() + 2;
  p->slot_bytes_ = SlotBytes(store);
  if (staging_bytes < p->slot_bytes_) {
    return InvalidArgument("--upload-budget: " + MiB(staging_bytes) +
                           " is smaller than one brick (" + MiB(p->slot_bytes_) + ")");
  }
  const uint64_t n = store.brick_count();
  // Slots needed: the coarsest level (pinned) and, at most, every payload brick.
  const LevelEntry& top = store.level(levels - 1);
  size_t coarsest = 0;
  for (uint64_t i = top.first_brick; i < n; ++i) coarsest += HasPayload(store.entry(i));
  const size_t payload = PayloadBricks(store);
  p->payload_bricks_ = payload;
  const size_t fixed = FixedBytes(store);
  const size_t need = fixed + std::max<size_t>(coarsest, 1) * p->slot_bytes_;
  if (gpu_budget_bytes < need) {
    return ResourceExhausted("--gpu-budget: " + MiB(gpu_budget_bytes) +
                             " is smaller than the coarsest level (" + MiB(need) + " needed)");
  }
  // Slot grid: x first, then z, then y, each within maxImageDimension3D.
  // In a linear image (lavapipe's) a trilinear sample reads two slices one
  // slice stride apart: with y second the stride was a whole atlas face
  // (4 MB at 62 x 15 slots of 66^3) and Colin27 drew at 5.2 stereo
  // frames/s, with z second it is one row of slots high (270 KB): 5.5. A
  // narrow atlas (z first) drew at 6.5 but took about 230 MB more RSS for
  // a 256 MiB pool (lavapipe seems to pad its 66-texel rows).
  const int max_dim = int(device.properties().limits.maxImageDimension3D);
  const size_t per_axis = size_t(std::max(1, max_dim / p->edge_));
  size_t want =
      std::min<size_t>((gpu_budget_bytes - fixed) / p->slot_bytes_, std::max<size_t>(payload, 1));
  want = std::min<size_t>(want, size_t(1) << 24);
  // Rows and layers rounded up when that stays inside the budget (a full
  // last row), else down.
  // Full rows when they fit the budget; else rows of equal length, so at
  // most one slot per row is lost to the box shape.
  size_t sx = std::min(want, per_axis);
  const size_t rows = (want + sx - 1) / sx;
  size_t sz = std::min(rows, per_axis);
  size_t sy = std::min((rows + sz - 1) / sz, per_axis);
  if (fixed + sx * sy * sz * p->slot_bytes_ > gpu_budget_bytes) {
    sx = std::max<size_t>(1, want / rows);
    if (sy > 1) sz = std::max<size_t>(1, rows / sy);
  }
  p->slot_grid_ = {int(sx), int(sy), int(sz)};
  const size_t slots = sx * sy * sz;
  if (slots < coarsest) {
    return ResourceExhausted("--gpu-budget: the coarsest level's " + std::to_string(coarsest) +
                             " bricks do not fit a " + std::to_string(max_dim) + "^3 atlas");
  }
  const bool wide = store.voxel_type() == BrickVoxelType::kU16;
  CVBAR_ASSIGN_OR_RETURN(p->atlas_, VulkanImageBuilder(device)
                                        .Extent3D(uint32_t(sx * p->edge_), uint32_t(sy * p->edge_),
                                                  uint32_t(sz * p->edge_))
                                        .Format(wide ? VK_FORMAT_R16_UNORM : VK_FORMAT_R8_UNORM)
                                        .Usage(VK_IMAGE_USAGE_SAMPLED_BIT)
                                        .Build());
  // Sampled in SHADER_READ_ONLY_OPTIMAL (the layout the combined image
  // sampler descriptor names), copied into in TRANSFER_DST_OPTIMAL: Submit
  // brackets its copies with the two transitions. Kept in GENERAL, as
  // before, the atlas was sampled in a layout other than its descriptor's
  // (a validation error every frame) and every copy region drew a
  // performance warning; a GPU driver may compress either way.
  CVBAR_RETURN_IF_ERROR(p->atlas_.TransitionNow(device, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL));
  const LevelEntry& l0 = store.level(0);
  p->grid0_ = {l0.grid[0], l0.grid[1], l0.grid[2]};
  CVBAR_ASSIGN_OR_RETURN(p->distance_, VulkanImageBuilder(device)
                                           .Extent3D(l0.grid[0], l0.grid[1], l0.grid[2])
                                           .Format(VK_FORMAT_R8_UINT)
                                           .Usage(VK_IMAGE_USAGE_SAMPLED_BIT)
                                           .Build());
  CVBAR_ASSIGN_OR_RETURN(p->linear_, VulkanSamplerBuilder(device).Linear(true).Build());
  CVBAR_ASSIGN_OR_RETURN(p->nearest_, VulkanSamplerBuilder(device).Linear(false).Build());
  CVBAR_ASSIGN_OR_RETURN(p->table_gpu_, VulkanBufferBuilder(device)
                                            .Size(n * 4)
                                            .Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT |
                                                   VK_BUFFER_USAGE_TRANSFER_DST_BIT)
                                            .Build());
  CVBAR_ASSIGN_OR_RETURN(p->misses_, VulkanBufferBuilder(device)
                                         .Size(((n + 31) / 32) * 4)
                                         .Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT)
                                         .HostVisible(/*for_readback=*/true)
                                         .Build());
  std::memset(p->misses_.mapped(), 0, p->misses_.size());
  CVBAR_RETURN_IF_ERROR(p->misses_.FlushForDevice());
  p->blocks_ = BrickBlocksPerAxis(store.brick_edge());
  p->block_words_ = int(BlockWords(store));
  CVBAR_ASSIGN_OR_RETURN(p->occupancy_, VulkanBufferBuilder(device)
                                            .Size(slots * size_t(p->block_words_) * 4)
                                            .Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT)
                                            .HostVisible()
                                            .Build());
  // Until a brick arrives every block counts as shown.
  std::memset(p->occupancy_.mapped(), 0xff, p->occupancy_.size());
  CVBAR_RETURN_IF_ERROR(p->occupancy_.FlushForDevice());
  p->slot_ranges_.assign(slots * size_t(2) * p->blocks_ * p->blocks_ * p->blocks_, 0);
  for (int i = 0; i <= 256; ++i) p->tf_prefix_[i] = i;  // every entry shown
  CVBAR_ASSIGN_OR_RETURN(p->params_, VulkanBufferBuilder(device)
                                         .Size(sizeof(PagedParams))
                                         .Usage(VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)
                                         .HostVisible()
                                         .Build());
  // Staging: the bricks of one frame plus a whole page table.
  CVBAR_ASSIGN_OR_RETURN(p->staging_, VulkanBufferBuilder(device)
                                          .Size(staging_bytes + n * 4 + kStagingAlign)
                                          .Usage(VK_BUFFER_USAGE_TRANSFER_SRC_BIT)
                                          .HostVisible()
                                          .Build());
  p->gpu_bytes_ = slots * p->slot_bytes_ + fixed;
  CVBAR_CHECK(p->gpu_bytes_ <= gpu_budget_bytes);

  PagedParams pp{};
  pp.slots[0] = int(sx);
  pp.slots[1] = int(sy);
  pp.slots[2] = int(sz);
  pp.slots[3] = store.brick_edge();
  const VkExtent3D ext = p->atlas_.extent();
  pp.atlas_inv[0] = 1.0f / float(ext.width);
  pp.atlas_inv[1] = 1.0f / float(ext.height);
  pp.atlas_inv[2] = 1.0f / float(ext.depth);
  pp.atlas_inv[3] = wide ? 1.0f / 65535.0f : 1.0f / 255.0f;
  for (int a = 0; a < 3; ++a) pp.dims0[a] = float(store.dims()[a]);
  for (int l = 0; l < levels; ++l) {
    const LevelEntry& le = store.level(l);
    for (int a = 0; a < 3; ++a) pp.level[l][a] = le.grid[a];
    pp.level[l][3] = int32_t(le.first_brick);
  }
  pp.blocks[0] = p->blocks_;
  pp.blocks[1] = store.brick_edge() / p->blocks_;
  pp.blocks[2] = p->block_words_;
  std::memcpy(p->params_.mapped(), &pp, sizeof(pp));
  CVBAR_RETURN_IF_ERROR(p->params_.FlushForDevice());

  p->slots_.resize(slots);
  p->free_.reserve(slots);
  for (size_t s = slots; s-- > 0;) p->free_.push_back(int(s));
  p->slot_of_.assign(n, -1);
  p->fixed_.assign(n, 0);
  p->table_.assign(n, 0);
  // The device buffer starts undefined: every entry "missing" until set.
  CVBAR_RETURN_IF_ERROR(p->table_gpu_.Upload(device, p->table_.data(), n * 4));
  p->dirty_flag_.assign(n, 0);
  p->dirty_.reserve(1024);
  p->copies_.reserve(staging_bytes / p->slot_bytes_ + 1);

  CVBAR_RETURN_IF_ERROR(device.CreateCommandBufferAndFence(&p->cmd_, &p->fence_));
  CVBAR_LOG(kInfo, "render", "brick pool: %zu slots of %d^3 (%zux%zux%zu), %s of %s GPU budget",
            slots, p->edge_, sx, sy, sz, MiB(p->gpu_bytes_).c_str(), MiB(gpu_budget_bytes).c_str());
  return p;
}

BrickPool::~BrickPool() {
  if (device_.handle() == VK_NULL_HANDLE) return;
  device_.WaitIdle();
  if (fence_ != VK_NULL_HANDLE) vkDestroyFence(device_.handle(), fence_, nullptr);
  if (cmd_ != VK_NULL_HANDLE)
    vkFreeCommandBuffers(device_.handle(), device_.command_pool(), 1, &cmd_);
}

uint32_t BrickPool::Entry(BrickId id) const {
  if (fixed_[id] != 0) return fixed_[id];
  return slot_of_[id] >= 0 ? kPageResident | uint32_t(slot_of_[id]) : kPageMissing;
}

void BrickPool::SetEntry(BrickId id) {
  const uint32_t e = Entry(id);
  if (e == table_[id]) return;
  table_[id] = e;
  if (!dirty_flag_[id]) {
    dirty_flag_[id] = 1;
    dirty_.push_back(id);
  }
}

void BrickPool::Unlink(int s) {
  Slot& sl = slots_[s];
  if (sl.prev >= 0)
    slots_[sl.prev].next = sl.next;
  else if (lru_head_ == s)
    lru_head_ = sl.next;
  if (sl.next >= 0)
    slots_[sl.next].prev = sl.prev;
  else if (lru_tail_ == s)
    lru_tail_ = sl.prev;
  sl.prev = sl.next = -1;
}

void BrickPool::PushBack(int s) {
  Slot& sl = slots_[s];
  sl.prev = lru_tail_;
  sl.next = -1;
  if (lru_tail_ >= 0)
    slots_[lru_tail_].next = s;
  else
    lru_head_ = s;
  lru_tail_ = s;
}

void BrickPool::Touch(BrickId id, uint64_t frame) {
  const int s = slot_of_[id];
  if (s < 0) return;
  slots_[s].last_use = frame;
  if (slots_[s].pinned) return;
  Unlink(s);
  PushBack(s);
}

void BrickPool::WriteOccupancy(int s) {
  const int n = blocks_ * blocks_ * blocks_;
  const uint16_t* r = &slot_ranges_[size_t(s) * 2 * n];
  uint32_t* words = static_cast<uint32_t*>(occupancy_.mapped()) + size_t(s) * block_words_;
  std::fill_n(words, block_words_, 0u);
  const int shift = store_.voxel_type() == BrickVoxelType::kU16 ? 8 : 0;
  for (int i = 0; i < n; ++i) {
    const int a = r[2 * i] >> shift;
    const int b = std::min(255, (r[2 * i + 1] + (1 << shift) - 1) >> shift);
    if (tf_prefix_[b + 1] - tf_prefix_[a] > 0) words[i >> 5] |= 1u << (i & 31);
  }
  occupancy_dirty_ = true;
}

bool BrickPool::Stage(BrickId id, const uint8_t* voxels, const std::vector<uint16_t>& ranges,
                      bool pin, uint64_t frame, uint64_t evict_before) {
  CVBAR_CHECK(id < slot_of_.size());
  if (slot_of_[id] >= 0) return true;
  // The ring: bricks from the start, the page table's words after them.
  const size_t offset = (staged_bytes_ + kStagingAlign - 1) / kStagingAlign * kStagingAlign;
  const size_t ring = staging_.size() - table_.size() * 4 - kStagingAlign;
  if (offset + slot_bytes_ > ring) return false;
  int s = -1;
  if (!free_.empty()) {
    s = free_.back();
    free_.pop_back();
  } else {
    // The least recently used slot, never one this frame uses.
    if (lru_head_ < 0 || slots_[lru_head_].last_use >= std::min(frame, evict_before)) return false;
    s = lru_head_;
    Unlink(s);
    const BrickId old = BrickId(slots_[s].brick);
    slot_of_[old] = -1;
    SetEntry(old);
    --used_slots_;
  }
  Slot& sl = slots_[s];
  sl.brick = id;
  sl.last_use = frame;
  sl.pinned = pin;
  if (!pin) PushBack(s);
  slot_of_[id] = s;
  ++used_slots_;
  std::memcpy(static_cast<uint8_t*>(staging_.mapped()) + offset, voxels, slot_bytes_);
  const size_t range_count = size_t(2) * blocks_ * blocks_ * blocks_;
  if (ranges.size() == range_count) {
    std::copy(ranges.begin(), ranges.end(), slot_ranges_.begin() + size_t(s) * range_count);
  } else {  // no ranges: every block shown
    std::fill_n(slot_ranges_.begin() + size_t(s) * range_count, range_count, uint16_t(0));
    for (size_t i = 1; i < range_count; i += 2) slot_ranges_[size_t(s) * range_count + i] = 65535;
  }
  WriteOccupancy(s);
  staged_bytes_ = offset + slot_bytes_;
  VkBufferImageCopy c{};
  c.bufferOffset = offset;
  c.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
  const int sx = slot_grid_[0], sz = slot_grid_[2];
  c.imageOffset = {int32_t((s % sx) * edge_), int32_t((s / (sx * sz)) * edge_),
                   int32_t(((s / sx) % sz) * edge_)};
  c.imageExtent = {uint32_t(edge_), uint32_t(edge_), uint32_t(edge_)};
  copies_.push_back(c);
  SetEntry(id);
  return true;
}

void BrickPool::MarkFailed(BrickId id) {
  fixed_[id] = kPageFailed;
  SetEntry(id);
}

Status BrickPool::SetTransferFunction(const TransferFunction& tf) {
  tf_prefix_[0] = 0;
  for (int i = 0; i < 256; ++i) tf_prefix_[i + 1] = tf_prefix_[i] + (tf.MaxAlpha(i, i) > 0 ? 1 : 0);
  for (size_t s = 0; s < slots_.size(); ++s)
    if (slots_[s].brick >= 0) WriteOccupancy(int(s));
  const uint64_t n = table_.size();
  const bool wide = store_.voxel_type() == BrickVoxelType::kU16;
  const int shift = wide ? 8 : 0;
  std::vector<uint8_t> occupied(size_t(grid0_[0]) * grid0_[1] * grid0_[2], 0);
  std::array<int, 3> lo = {grid0_[0], grid0_[1], grid0_[2]}, hi = {-1, -1, -1};
  size_t visible = 0;
  for (uint64_t i = 0; i < n; ++i) {
    const BrickEntry& e = store_.entry(i);
    if (fixed_[i] == kPageFailed) continue;
    // [min, max] over the stored voxels: what trilinear samples can read.
    const int a = e.min >> shift, b = (e.max + (1 << shift) - 1) >> shift;
    const bool shows = tf.MaxAlpha(a, std::min(b, 255)) > 0;
    uint32_t f = 0;
    if (!shows || (e.flags & kBrickBlack)) {
      f = kPageSkip;
    } else if (e.flags & kBrickWhite) {
      f = kPageConstant | uint32_t(std::lround(std::clamp<double>(e.mean, 0, wide ? 65535 : 255)));
    }
    fixed_[i] = f;
    SetEntry(BrickId(i));
    if (e.level == 0 && f != kPageSkip) {
      occupied[e.x + size_t(grid0_[0]) * (e.y + size_t(grid0_[1]) * e.z)] = 1;
      ++visible;
      const int c[3] = {int(e.x), int(e.y), int(e.z)};
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], c[k]);
        hi[k] = std::max(hi[k], c[k]);
      }
    }
  }
  occupied_fraction_ = occupied.empty() ? 0 : double(visible) / double(occupied.size());
  const int edge = store_.brick_edge();
  for (int k = 0; k < 3; ++k) {
    const double d = store_.dims()[k];
    occupied_box_[k] = float(lo[k] * edge / d);
    occupied_box_[3 + k] = float(std::min(double((hi[k] + 1) * edge), d) / d);
  }
  std::vector<uint8_t> dist = ChebyshevDistance(occupied, grid0_);
  CVBAR_RETURN_IF_ERROR(distance_.Upload(device_, dist.data(), dist.size()));
  CVBAR_LOG(kDebug, "render", "paged: %.1f%% of level-0 bricks visible", 100 * occupied_fraction_);
  return OkStatus();
}

Status BrickPool::BeginFrame(std::vector<BrickId>* misses) {
  if (pending_) {
    CVBAR_VK_RETURN_IF_ERROR(vkWaitForFences(device_.handle(), 1, &fence_, VK_TRUE, UINT64_MAX));
    pending_ = false;
  }
  misses->clear();
  CVBAR_RETURN_IF_ERROR(misses_.InvalidateForHost());
  uint32_t* bits = static_cast<uint32_t*>(misses_.mapped());
  const size_t words = misses_.size() / 4;
  for (size_t w = 0; w < words; ++w) {
    uint32_t v = bits[w];
    if (v == 0) continue;
    bits[w] = 0;
    while (v != 0) {
      const int b = __builtin_ctz(v);
      v &= v - 1;
      const uint64_t id = w * 32 + b;
      if (id < table_.size()) misses->push_back(BrickId(id));
    }
  }
  return misses_.FlushForDevice();
}

Status BrickPool::Submit() {
  if (occupancy_dirty_) {
    // Host-visible, read by the next frame's dispatch (the last one's fence
    // has been waited for).
    CVBAR_RETURN_IF_ERROR(occupancy_.FlushForDevice());
    occupancy_dirty_ = false;
  }
  if (copies_.empty() && dirty_.empty()) return OkStatus();
  // The page table's changed words, in runs, after the bricks in the ring.
  std::sort(dirty_.begin(), dirty_.end());
  size_t offset = (staged_bytes_ + kStagingAlign - 1) / kStagingAlign * kStagingAlign;
  uint8_t* base = static_cast<uint8_t*>(staging_.mapped());
  table_copies_.clear();
  for (size_t i = 0; i < dirty_.size();) {
    size_t j = i + 1;
    while (j < dirty_.size() && dirty_[j] == dirty_[j - 1] + 1) ++j;
    const size_t words = j - i;
    std::memcpy(base + offset, &table_[dirty_[i]], words * 4);
    table_copies_.push_back({offset, VkDeviceSize(dirty_[i]) * 4, words * 4});
    offset += words * 4;
    i = j;
  }
  for (uint32_t id : dirty_) dirty_flag_[id] = 0;
  dirty_.clear();
  CVBAR_CHECK(offset <= staging_.size());
  CVBAR_RETURN_IF_ERROR(staging_.FlushForDevice());

  CVBAR_VK_RETURN_IF_ERROR(vkResetCommandBuffer(cmd_, 0));
  VkCommandBufferBeginInfo begin{};
  begin.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO;
  begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  CVBAR_VK_RETURN_IF_ERROR(vkBeginCommandBuffer(cmd_, &begin));
  // Earlier frames' reads of the slots and entries before these writes.
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
                       0, 0, nullptr, 0, nullptr, 0, nullptr);
  if (!copies_.empty()) {
    // Old layout SHADER_READ_ONLY_OPTIMAL, not UNDEFINED: the other slots keep their texels.
    atlas_.RecordBarrier(cmd_, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                         VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                         VK_ACCESS_SHADER_READ_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_ACCESS_TRANSFER_WRITE_BIT);
    vkCmdCopyBufferToImage(cmd_, staging_.handle(), atlas_.handle(),
                           VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, uint32_t(copies_.size()),
                           copies_.data());
    atlas_.RecordBarrier(cmd_, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                         VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                         VK_ACCESS_SHADER_READ_BIT);
  }
  if (!table_copies_.empty()) {
    vkCmdCopyBuffer(cmd_, staging_.handle(), table_gpu_.handle(), uint32_t(table_copies_.size()),
                    table_copies_.data());
  }
  // The frame's ray marcher (a later submission on this queue) reads them.
  VkMemoryBarrier mb{};
  mb.sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER;
  mb.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                       0, 1, &mb, 0, nullptr, 0, nullptr);
  CVBAR_VK_RETURN_IF_ERROR(vkEndCommandBuffer(cmd_));
  CVBAR_RETURN_IF_ERROR(device_.Submit(cmd_, fence_));
  pending_ = true;
  copies_.clear();
  staged_bytes_ = 0;
  return OkStatus();
}

void BrickPool::FillBindings(VolumeBindings* b) const {
  b->volume_view = atlas_.view();
  b->volume_sampler = linear_.handle();
  b->distance_view = distance_.view();
  b->distance_sampler = nearest_.handle();
  b->grid_dims = grid0_;
  b->brick_size = store_.brick_edge();
  b->occupied_box = occupied_box_;
  b->colour = false;
  b->wide = store_.voxel_type() == BrickVoxelType::kU16;
  b->page_table = table_gpu_.handle();
  b->page_table_bytes = table_gpu_.size();
  b->misses = misses_.handle();
  b->misses_bytes = misses_.size();
  b->occupancy = occupancy_.handle();
  b->occupancy_bytes = occupancy_.size();
  b->paged_params = params_.handle();
  b->paged_params_bytes = sizeof(PagedParams);
  b->levels = store_.level_count();
}

// -------------------------------------------------------- PagedVolumeSource

std::string PagedVolumeStats::Summary() const {
  char text[440];
  std::snprintf(text, sizeof text,
                "pixel error %.2f, requested %llu, resident RAM %llu / GPU %llu bricks (%.1f / "
                "%.1f MiB of %.0f / "
                "%.0f MiB), uploaded %.2f MB/frame, misses %.1f/frame, decode %.0f MB/s, %s",
                pixel_error, (unsigned long long)requested, (unsigned long long)ram_bricks,
                (unsigned long long)gpu_bricks, ram_peak_bytes / 1048576.0, gpu_bytes / 1048576.0,
                ram_budget_bytes / 1048576.0, gpu_budget_bytes / 1048576.0,
                frames ? 1e-6 * double(uploaded_bytes_total) / double(frames) : 0.0,
                frames ? double(misses_total) / double(frames) : 0.0, decode_mb_per_s,
                complete_since >= 0
                    ? ("complete since frame " + std::to_string(complete_since)).c_str()
                    : "not complete");
  return text;
}

Result<std::unique_ptr<PagedVolumeSource>> PagedVolumeSource::Create(
    const VulkanDevice& device, std::shared_ptr<const BrickStore> store,
    const PagedVolumeOptions& options) {
  CVBAR_CHECK(store != nullptr);
  CVBAR_RETURN_IF_ERROR(options.Check());
  std::unique_ptr<PagedVolumeSource> src(new PagedVolumeSource(store));
  src->options_ = options;
  size_t gpu_budget = options.gpu_budget_bytes;
  if (gpu_budget == 0) {
    gpu_budget = DeviceBudgetBytes(device);
    if (gpu_budget == 0) gpu_budget = size_t(256) << 20;
  }
  src->options_.gpu_budget_bytes = gpu_budget;
  const FileHeader& h = store->header();
  src->info_.dims = store->dims();
  src->info_.spacing_m = Eigen::Vector3d(h.spacing_m[0], h.spacing_m[1], h.spacing_m[2]);
  src->info_.ras_from_index =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.ras_from_index);
  src->info_.anatomical = h.anatomical != 0;
  src->info_.name = store->path();
  // The pool first: a budget it refuses is named before the cache loads anything.
  CVBAR_ASSIGN_OR_RETURN(
      src->pool_, BrickPool::Create(device, *store, gpu_budget, options.upload_budget_bytes));
  CVBAR_ASSIGN_OR_RETURN(src->cache_,
                         BrickCache::Create(store, {.ram_budget_bytes = options.ram_budget_bytes,
                                                    .workers = options.workers}));
  BrickSchedulerOptions so;
  so.pixel_error = options.pixel_error;
  // The visible set must fit both tiers, with a quarter left for prefetch
  // and for the bricks a moving head is trading in.
  {
    const LevelEntry& top = store->level(store->level_count() - 1);
    const size_t pinned = size_t(top.grid[0]) * top.grid[1] * top.grid[2];
    const size_t ram_bricks = options.ram_budget_bytes / BrickCache::BrickBytes(*store);
    const size_t room = std::min(size_t(src->pool_->slot_count()), ram_bricks);
    // Room for every brick: no limit (the pool is never larger than that).
    if (options.fit_budget && room < src->pool_->payload_bricks())
      so.max_visible_bricks = std::max<size_t>(1, (room - std::min(room, pinned)) * 3 / 4);
  }
  src->scheduler_ = std::make_unique<BrickScheduler>(*store, so);
  // The coarsest level, pinned (the cache loaded it in Create).
  const LevelEntry& top = store->level(store->level_count() - 1);
  const uint64_t top_count = uint64_t(top.grid[0]) * top.grid[1] * top.grid[2];
  std::vector<BrickId> dummy;
  CVBAR_RETURN_IF_ERROR(src->pool_->BeginFrame(&dummy));
  for (uint64_t i = 0; i < top_count; ++i) {
    const BrickId id = BrickId(top.first_brick + i);
    if (!HasPayload(store->entry(id))) continue;
    std::shared_ptr<const BrickData> data = src->cache_->Get(id);
    if (data == nullptr) {
      return Internal(BrickName(store->path(), store->level_count() - 1, int(store->entry(id).x),
                                int(store->entry(id).y), int(store->entry(id).z)) +
                      ": coarsest brick not in RAM after the cache started");
    }
    if (!src->pool_->Stage(id, data->voxels.data(), data->block_ranges, /*pin=*/true, 0, 0)) {
      CVBAR_RETURN_IF_ERROR(src->pool_->Submit());
      CVBAR_RETURN_IF_ERROR(src->pool_->BeginFrame(&dummy));
      CVBAR_CHECK(src->pool_->Stage(id, data->voxels.data(), data->block_ranges, true, 0, 0));
    }
  }
  CVBAR_RETURN_IF_ERROR(src->pool_->Submit());
  CVBAR_RETURN_IF_ERROR(src->pool_->BeginFrame(&dummy));
  src->requests_.reserve(4096);
  src->order_.reserve(4096);
  return src;
}

PagedVolumeSource::~PagedVolumeSource() = default;

Status PagedVolumeSource::SetTransferFunction(const TransferFunction& tf) {
  scheduler_->SetTransferFunction(tf);
  CVBAR_RETURN_IF_ERROR(pool_->SetTransferFunction(tf));
  // Set-up path: the new entries reach the GPU now.
  std::vector<BrickId> dummy;
  CVBAR_RETURN_IF_ERROR(pool_->Submit());
  return pool_->BeginFrame(&dummy);
}

// Frames a slot must have gone unused before a prefetched brick may take it.
constexpr uint64_t kPrefetchEvictAge = 30;

Status PagedVolumeSource::PrepareFrame(const StereoFrame& frame, const SceneState& scene,
                                       int pixel_stride) {
  const uint64_t f = ++stats_.frames;
  CVBAR_RETURN_IF_ERROR(pool_->BeginFrame(&misses_));
  stats_.misses_last = misses_.size();
  stats_.misses_total += misses_.size();
  for (Status& s : cache_->TakeFailures()) {
    CVBAR_LOG(kWarn, "render", "%s; drawing its coarser level", s.message().c_str());
    failures_.push_back(std::move(s));
  }
  scheduler_->Plan(frame, info_, scene.volume, pixel_stride, misses_, &requests_);
  cache_->Request(requests_);
  stats_.requested = requests_.size();
  // Most wanted first: the order the cache loads them in.
  order_ = requests_;
  std::sort(order_.begin(), order_.end(), [](const BrickRequest& a, const BrickRequest& b) {
    return a.tier != b.tier ? a.tier < b.tier : a.score > b.score;
  });
  size_t budget = options_.upload_budget_bytes;
  if (upload_bytes_per_ms_ > 0) {
    budget = std::min(budget, size_t(upload_bytes_per_ms_ * options_.upload_budget_ms));
  }
  const size_t brick = pool_->SlotBytes(*store_);
  size_t uploaded = 0;
  uint64_t visible_missing = 0;
  bool room = true;
  const int64_t t0 = MonotonicNowNs();
  for (const BrickRequest& r : order_) {
    if (pool_->resident(r.id)) {
      // Only what the view draws now is protected from this frame's
      // evictions; a resident prefetched or recent brick keeps its age.
      if (r.tier == BrickPriority::kVisible) pool_->Touch(r.id, f);
      continue;
    }
    const uint32_t e = pool_->entry(r.id);
    if (e == kPageFailed || e == kPageSkip || (e & kPageConstant)) continue;
    if (cache_->failed(r.id)) {
      pool_->MarkFailed(r.id);
      continue;
    }
    if (r.tier == BrickPriority::kVisible) ++visible_missing;
    if (!room || r.tier == BrickPriority::kRecent) continue;
    // At least one brick a frame, then within the bytes and the time.
    if (uploaded > 0 && uploaded + brick > budget) {
      room = false;
      continue;
    }
    std::shared_ptr<const BrickData> data = cache_->Get(r.id);
    if (data == nullptr) continue;
    // A prefetched brick takes a free slot or one unused for
    // kPrefetchEvictAge frames, never one the view drew lately: measured on
    // the 2048^3 store, prefetch that evicted by plain LRU kept the held
    // view from ever completing.
    const bool visible = r.tier == BrickPriority::kVisible;
    const uint64_t evict_before = visible ? f : (f > kPrefetchEvictAge ? f - kPrefetchEvictAge : 0);
    if (!pool_->Stage(r.id, data->voxels.data(), data->block_ranges, false, f, evict_before)) {
      if (visible) room = false;
      continue;
    }
    uploaded += brick;
    if (r.tier == BrickPriority::kVisible) --visible_missing;
  }
  // Failed bricks the rays missed (not requested again by the scheduler).
  for (BrickId id : misses_)
    if (cache_->failed(id) && pool_->entry(id) != kPageFailed) pool_->MarkFailed(id);
  const int64_t staged_ns = MonotonicNowNs() - t0;
  CVBAR_RETURN_IF_ERROR(pool_->Submit());
  if (uploaded > 0 && staged_ns > 0) {
    // Host staging bandwidth, smoothed (bytes per ms).
    const double rate = double(uploaded) / (1e-6 * double(staged_ns));
    upload_bytes_per_ms_ =
        upload_bytes_per_ms_ > 0 ? 0.8 * upload_bytes_per_ms_ + 0.2 * rate : rate;
  }
  stats_.uploaded_bytes_last = uploaded;
  stats_.uploaded_bytes_total += uploaded;
  stats_.uploaded_bricks_total += uploaded / brick;
  stats_.upload_peak_bytes = std::max<uint64_t>(stats_.upload_peak_bytes, uploaded);
  stats_.visible_missing = visible_missing;
  // Complete: the last frame's rays found everything and nothing visible waits.
  if (misses_.empty() && visible_missing == 0) {
    if (stats_.complete_since < 0) stats_.complete_since = int64_t(frame.index);
  } else {
    stats_.complete_since = -1;
  }
  return OkStatus();
}

VolumeBindings PagedVolumeSource::bindings() const {
  VolumeBindings b;
  pool_->FillBindings(&b);
  // The error the scheduler could afford this frame, so the rays ask for
  // the levels it is bringing in.
  b.pixel_error = PixelError();
  return b;
}

PagedVolumeStats PagedVolumeSource::stats() const {
  PagedVolumeStats s = stats_;
  const BrickCacheStats c = cache_->stats();
  s.ram_bricks = c.ram_bricks;
  s.ram_bytes = c.ram_bytes;
  s.ram_peak_bytes = c.ram_peak_bytes;
  s.ram_budget_bytes = c.ram_budget_bytes;
  s.failed = c.failed;
  s.decode_mb_per_s = c.decode_mb_per_s();
  s.gpu_bricks = uint64_t(pool_->used_slots());
  s.gpu_slots = uint64_t(pool_->slot_count());
  s.gpu_bytes = pool_->gpu_bytes();
  s.gpu_budget_bytes = options_.gpu_budget_bytes;
  s.upload_mb_per_s = upload_bytes_per_ms_ * 1e-3;
  s.pixel_error = PixelError();
  return s;
}

std::vector<Status> PagedVolumeSource::TakeFailures() {
  std::vector<Status> out;
  out.swap(failures_);
  return out;
}

Result<Volume> ReadLevel(const BrickStore& store, int top) {
  CVBAR_CHECK(top >= 0 && top < store.level_count());
  const LevelEntry& le = store.level(top);
  const int n = store.brick_edge(), e = n + 2;
  const bool wide = store.voxel_type() == BrickVoxelType::kU16;
  Volume v;
  v.dims = {le.dims[0], le.dims[1], le.dims[2]};
  const FileHeader& h = store.header();
  const double f = std::ldexp(1.0, top);
  v.spacing_m = Eigen::Vector3d(h.spacing_m[0], h.spacing_m[1], h.spacing_m[2]) * f;
  v.ras_from_index =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.ras_from_index) * f;
  v.anatomical = h.anatomical != 0;
  v.window_low = h.window_low;
  v.window_high = h.window_high;
  v.source = store.path();
  v.voxels.assign(v.voxel_count(), 0);
  if (wide) v.voxels16.assign(v.voxel_count(), 0);
  std::vector<uint8_t> raw;
  for (int bz = 0; bz < le.grid[2]; ++bz)
    for (int by = 0; by < le.grid[1]; ++by)
      for (int bx = 0; bx < le.grid[0]; ++bx) {
        CVBAR_RETURN_IF_ERROR(store.ReadBrick(top, bx, by, bz, &raw));
        for (int z = 0; z < n && bz * n + z < v.dims[2]; ++z)
          for (int y = 0; y < n && by * n + y < v.dims[1]; ++y)
            for (int x = 0; x < n && bx * n + x < v.dims[0]; ++x) {
              const size_t src = size_t(x + 1) + e * (size_t(y + 1) + e * size_t(z + 1));
              const size_t dst = size_t(bx * n + x) +
                                 v.dims[0] * (size_t(by * n + y) + v.dims[1] * size_t(bz * n + z));
              if (wide) {
                uint16_t w;
                std::memcpy(&w, &raw[2 * src], 2);
                v.voxels16[dst] = w;
                v.voxels[dst] = uint8_t((w + 128) / 257);
              } else {
                v.voxels[dst] = raw[src];
              }
            }
      }
  return v;
}

Result<Volume> ReadLookLevel(const BrickStore& store, size_t max_voxels) {
  int level = store.level_count() - 1;
  while (level > 0) {
    const LevelEntry& le = store.level(level - 1);
    if (size_t(le.dims[0]) * le.dims[1] * le.dims[2] > max_voxels) break;
    --level;
  }
  return ReadLevel(store, level);
}

bool IsBrickStorePath(const std::string& path) {
  if (path.size() >= 5 && path.compare(path.size() - 5, 5, ".cvbs") == 0) return true;
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  return in.read(magic, 4) && std::memcmp(magic, kBrickStoreMagic, 4) == 0;
}

}  // namespace cvbar
