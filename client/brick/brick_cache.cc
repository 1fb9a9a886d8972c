// BrickCache: one mutex guards the bookkeeping (per-brick slots, the wanted
// list, the budget); workers hold it only to pick a brick and to publish it,
// never while reading or decoding. A worker reserves the brick's bytes before
// it decodes, so resident + in-flight bytes never pass the budget.
//
// Why dense per-brick slots rather than a map: the store's mmapped index
// already costs 128 bytes per brick, a slot about 40 more; in return Get(),
// Request() and the eviction tests are array lookups without allocation.
#include "client/brick/brick_cache.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>

namespace cvbar {

Status BrickCacheOptions::Check() const {
  if (ram_budget_bytes == 0) return InvalidArgument("ram_budget_bytes: must be > 0");
  if (workers < 1 || workers > 64) {
    return InvalidArgument("workers: " + std::to_string(workers) + " is not in [1, 64]");
  }
  return OkStatus();
}

double BrickCacheStats::decode_mb_per_s() const {
  return decode_seconds > 0 ? double(decoded_bytes) / decode_seconds / 1e6 : 0;
}

namespace {

constexpr uint32_t kNotWanted = std::numeric_limits<uint32_t>::max();

enum class SlotState : uint8_t { kAbsent, kLoading, kResident, kFailed };

// Black, white and empty bricks are described by their entry alone.
bool HasPayload(const BrickEntry& e) {
  return e.compressed_bytes > 0 && (e.flags & (kBrickBlack | kBrickWhite | kBrickEmpty)) == 0;
}

}  // namespace

struct BrickCache::Impl {
  struct Slot {
    std::shared_ptr<const BrickData> data;  // set while kResident
    uint64_t last_use = 0;                  // use clock at the last Get()/Request()
    uint32_t rank = kNotWanted;             // position in wanted (0 = most wanted)
    SlotState state = SlotState::kAbsent;
    bool pinned = false;  // coarsest level: never evicted
  };

  std::shared_ptr<const BrickStore> store;
  BrickCacheOptions options;
  size_t brick_bytes = 0;  // (N+2)^3 * voxel bytes and the block ranges

  mutable std::mutex mu;
  std::condition_variable work_cv;  // workers: a new Request() or stop
  std::condition_variable idle_cv;  // WaitIdle(): a brick finished
  std::vector<Slot> slots;          // by BrickId
  std::vector<BrickId> wanted;      // sorted by (tier, score desc), payload only, unique
  size_t cursor = 0;                // wanted[0, cursor) are not kAbsent
  bool blocked = false;             // no room for wanted[cursor] until the next Request()
  int loading = 0;                  // bricks being decoded now
  std::vector<BrickId> resident;    // unordered; the eviction candidates
  std::vector<BrickId> arrivals;
  std::vector<Status> failures;
  uint64_t use_clock = 0;
  size_t reserved_bytes = 0;  // resident + loading
  BrickCacheStats stats;
  bool stop = false;
  std::vector<std::thread> threads;

  // Reads and decodes one brick outside the lock.
  Status Decode(BrickId id, BrickData* out, double* seconds) const {
    const BrickEntry& e = store->entry(id);
    const auto t0 = std::chrono::steady_clock::now();
    out->id = id;
    Status st = store->ReadBrick(e.level, int(e.x), int(e.y), int(e.z), &out->voxels);
    if (st.ok())
      BrickBlockRanges(out->voxels.data(), store->brick_edge(), store->voxel_type(),
                       &out->block_ranges);
    *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return st;
  }

  // The next wanted brick not in RAM, or kNotWanted. Holds mu.
  BrickId NextLocked() {
    while (cursor < wanted.size() && slots[wanted[cursor]].state != SlotState::kAbsent) ++cursor;
    return cursor < wanted.size() ? wanted[cursor] : kNotWanted;
  }

  bool IdleLocked() { return loading == 0 && (blocked || NextLocked() == kNotWanted); }

  // Makes room for `need` more bytes for a brick of rank `rank`: evicts the
  // least recently used unwanted brick first, then the least wanted brick
  // behind `rank`; never a pinned one. False when nothing may go. Holds mu.
  bool MakeRoomLocked(size_t need, uint32_t rank) {
    while (reserved_bytes + need > options.ram_budget_bytes) {
      size_t best = resident.size();
      for (size_t i = 0; i < resident.size(); ++i) {
        const Slot& s = slots[resident[i]];
        if (s.pinned || (s.rank != kNotWanted && s.rank <= rank)) continue;
        if (best == resident.size()) {
          best = i;
          continue;
        }
        const Slot& b = slots[resident[best]];
        // Unwanted (rank kNotWanted, the largest) before wanted; among
        // unwanted the oldest use; among wanted the least wanted.
        if (s.rank > b.rank || (s.rank == b.rank && s.last_use < b.last_use)) best = i;
      }
      if (best == resident.size()) return false;
      const BrickId victim = resident[best];
      resident[best] = resident.back();
      resident.pop_back();
      Slot& v = slots[victim];
      v.data.reset();  // a caller holding it from Get() keeps its copy alive
      v.state = SlotState::kAbsent;
      reserved_bytes -= brick_bytes;
      stats.ram_bytes -= brick_bytes;
      --stats.ram_bricks;
      ++stats.evicted;
      if (v.rank != kNotWanted) cursor = std::min<size_t>(cursor, v.rank);
    }
    return true;
  }

  // Publishes a decoded brick (or its failure). Holds mu; the brick's bytes
  // are already reserved.
  void FinishLocked(BrickId id, Status st, std::shared_ptr<const BrickData> data, double seconds) {
    Slot& s = slots[id];
    stats.decode_seconds += seconds;
    if (!st.ok()) {
      s.state = SlotState::kFailed;
      reserved_bytes -= brick_bytes;
      ++stats.failed;
      failures.push_back(std::move(st));
      blocked = false;  // its reservation is free again
      return;
    }
    s.state = SlotState::kResident;
    s.data = std::move(data);
    s.last_use = ++use_clock;
    resident.push_back(id);
    arrivals.push_back(id);
    stats.ram_bytes += brick_bytes;
    ++stats.ram_bricks;
    ++stats.loaded;
    stats.read_bytes += store->entry(id).compressed_bytes;
    stats.decoded_bytes += store->brick_raw_bytes();
  }

  void Worker() {
    std::unique_lock lock(mu);
    while (true) {
      BrickId id = kNotWanted;
      work_cv.wait(lock, [&] {
        if (stop) return true;
        if (blocked) return false;
        id = NextLocked();
        if (id == kNotWanted) return false;
        if (MakeRoomLocked(brick_bytes, slots[id].rank)) return true;
        blocked = true;  // nothing may go until the wanted list changes
        idle_cv.notify_all();
        return false;
      });
      if (stop) return;
      // Reserve, then decode without the lock.
      slots[id].state = SlotState::kLoading;
      reserved_bytes += brick_bytes;
      stats.ram_peak_bytes = std::max(stats.ram_peak_bytes, reserved_bytes);
      ++loading;
      lock.unlock();
      auto data = std::make_shared<BrickData>();
      double seconds = 0;
      Status st = Decode(id, data.get(), &seconds);
      lock.lock();
      --loading;
      FinishLocked(id, std::move(st), std::move(data), seconds);
      idle_cv.notify_all();
    }
  }
};

BrickCache::BrickCache(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

BrickCache::~BrickCache() {
  {
    std::lock_guard lock(impl_->mu);
    impl_->stop = true;
  }
  impl_->work_cv.notify_all();
  for (std::thread& t : impl_->threads) t.join();
}

size_t BrickCache::BrickBytes(const BrickStore& store) {
  const size_t b = size_t(BrickBlocksPerAxis(store.brick_edge()));
  return store.brick_raw_bytes() + 4 * b * b * b;
}

Result<std::unique_ptr<BrickCache>> BrickCache::Create(std::shared_ptr<const BrickStore> store,
                                                       const BrickCacheOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  if (store == nullptr) return InvalidArgument("BrickCache: no store");
  auto impl = std::make_unique<Impl>();
  impl->store = store;
  impl->options = options;
  impl->brick_bytes = BrickBytes(*store);
  impl->slots.resize(store->brick_count());
  impl->stats.ram_budget_bytes = options.ram_budget_bytes;

  // The coarsest level, pinned: checked against the budget, then decoded
  // here, before any worker runs.
  const LevelEntry& top = store->level(store->level_count() - 1);
  const uint64_t top_count = uint64_t(top.grid[0]) * top.grid[1] * top.grid[2];
  uint64_t need = 0;
  for (uint64_t i = 0; i < top_count; ++i) {
    if (HasPayload(store->entry(top.first_brick + i))) need += impl->brick_bytes;
  }
  if (need > options.ram_budget_bytes) {
    return ResourceExhausted(
        store->path() + ": ram budget " + std::to_string(options.ram_budget_bytes) +
        " bytes is smaller than the coarsest level (" + std::to_string(need) + " bytes needed)");
  }
  for (uint64_t i = 0; i < top_count; ++i) {
    const BrickId id = BrickId(top.first_brick + i);
    if (!HasPayload(store->entry(id))) continue;
    auto data = std::make_shared<BrickData>();
    double seconds = 0;
    Status st = impl->Decode(id, data.get(), &seconds);
    if (!st.ok()) return st;
    impl->slots[id].pinned = true;
    impl->reserved_bytes += impl->brick_bytes;
    impl->FinishLocked(id, OkStatus(), std::move(data), seconds);
  }
  impl->stats.ram_peak_bytes = impl->reserved_bytes;

  std::unique_ptr<BrickCache> cache(new BrickCache(std::move(impl)));
  Impl* p = cache->impl_.get();
  for (int i = 0; i < options.workers; ++i) p->threads.emplace_back([p] { p->Worker(); });
  return cache;
}

const BrickStore& BrickCache::store() const { return *impl_->store; }

void BrickCache::Request(std::vector<BrickRequest> wanted) {
  // Order outside the lock: tier, then score (larger first; NaN last), then id.
  for (BrickRequest& r : wanted) {
    if (std::isnan(r.score)) r.score = -std::numeric_limits<float>::infinity();
  }
  std::sort(wanted.begin(), wanted.end(), [](const BrickRequest& a, const BrickRequest& b) {
    if (a.tier != b.tier) return a.tier < b.tier;
    if (a.score != b.score) return a.score > b.score;
    return a.id < b.id;
  });
  Impl& m = *impl_;
  const BrickStore& store = *m.store;
  {
    std::lock_guard lock(m.mu);
    for (BrickId id : m.wanted) m.slots[id].rank = kNotWanted;
    m.wanted.clear();
    const uint64_t use = ++m.use_clock;
    for (const BrickRequest& r : wanted) {
      if (r.id >= m.slots.size()) continue;
      Impl::Slot& s = m.slots[r.id];
      // Unique (the first, most urgent, wins), with payload, not failed.
      if (s.rank != kNotWanted || s.state == SlotState::kFailed || !HasPayload(store.entry(r.id)))
        continue;
      s.rank = uint32_t(m.wanted.size());
      s.last_use = use;
      m.wanted.push_back(r.id);
    }
    m.cursor = 0;
    m.blocked = false;
    m.stats.wanted = m.wanted.size();
  }
  m.work_cv.notify_all();
}

std::shared_ptr<const BrickData> BrickCache::Get(BrickId id) {
  std::lock_guard lock(impl_->mu);
  if (id >= impl_->slots.size()) return nullptr;
  Impl::Slot& s = impl_->slots[id];
  if (s.state != SlotState::kResident) return nullptr;
  s.last_use = ++impl_->use_clock;
  return s.data;
}

bool BrickCache::resident(BrickId id) const {
  std::lock_guard lock(impl_->mu);
  return id < impl_->slots.size() && impl_->slots[id].state == SlotState::kResident;
}

void BrickCache::TakeArrivals(std::vector<BrickId>* out) {
  std::lock_guard lock(impl_->mu);
  // A brick evicted before anyone took it is no longer news.
  for (BrickId id : impl_->arrivals) {
    if (impl_->slots[id].state == SlotState::kResident) out->push_back(id);
  }
  impl_->arrivals.clear();
}

std::vector<Status> BrickCache::TakeFailures() {
  std::lock_guard lock(impl_->mu);
  std::vector<Status> out;
  out.swap(impl_->failures);
  return out;
}

bool BrickCache::failed(BrickId id) const {
  std::lock_guard lock(impl_->mu);
  return id < impl_->slots.size() && impl_->slots[id].state == SlotState::kFailed;
}

BrickCacheStats BrickCache::stats() const {
  std::lock_guard lock(impl_->mu);
  BrickCacheStats s = impl_->stats;
  s.wanted_missing = 0;
  for (BrickId id : impl_->wanted)
    s.wanted_missing += impl_->slots[id].state != SlotState::kResident;
  return s;
}

bool BrickCache::WaitIdle(double timeout_s) {
  std::unique_lock lock(impl_->mu);
  return impl_->idle_cv.wait_for(lock, std::chrono::duration<double>(timeout_s),
                                 [&] { return impl_->IdleLocked(); });
}

}  // namespace cvbar
