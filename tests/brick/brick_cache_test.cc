// BrickCache, the RAM tier: arrivals equal the store's voxels, the byte
// budget holds under pressure, eviction by last use that spares bricks
// wanted ahead and the pinned coarsest level, failures reported once, and
// black/white bricks ignored. Small stores are written into a temp dir.
#include "client/brick/brick_cache.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <set>

#include "client/brick/brick_writer.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::TempDir;

constexpr double kWait = 60;  // seconds; a generous bound, never a timing check

// A 70 x 50 x 40 u8 ramp with a little texture, every brick with payload
// (black 0, white 1), N = 16: levels 70x50x40 -> 35x25x20 -> 18x13x10 -> 9x7x5,
// grids 5x4x3, 3x2x2, 2x1x1, 1x1x1.
std::string WritePattern(const TempDir& dir, const std::string& name) {
  Volume v;
  v.dims = {70, 50, 40};
  for (int z = 0; z < 40; ++z)
    for (int y = 0; y < 50; ++y)
      for (int x = 0; x < 70; ++x) v.voxels.push_back(uint8_t(20 + (x * 3 + y * 5 + z * 7) % 200));
  v.source = "pattern";
  BrickWriterOptions o;
  o.brick_edge = 16;
  o.black = 0;
  o.white = 1;
  const std::string path = dir / name;
  auto src = MakeVolumeSource(std::move(v));
  EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
  return path;
}

// The procedural 128^3 volume at N = 16 (black shell outside the ball,
// white core): 512 + 64 + 8 + 1 bricks.
std::string WriteProcedural(const TempDir& dir) {
  const std::string path = dir / "proc.cvbs";
  auto src = MakeProceduralSource(128);
  BrickWriterOptions o;
  o.brick_edge = 16;
  EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
  return path;
}

std::shared_ptr<const BrickStore> Open(const std::string& path) {
  auto s = BrickStore::Open(path);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::shared_ptr<const BrickStore>(std::move(s).value()) : nullptr;
}

bool HasPayload(const BrickEntry& e) {
  return e.compressed_bytes > 0 && (e.flags & (kBrickBlack | kBrickWhite | kBrickEmpty)) == 0;
}

// The ids of the bricks with payload at `level`.
std::vector<BrickId> PayloadBricks(const BrickStore& s, int level) {
  std::vector<BrickId> ids;
  const LevelEntry& l = s.level(level);
  for (uint64_t i = 0; i < uint64_t(l.grid[0]) * l.grid[1] * l.grid[2]; ++i) {
    if (HasPayload(s.entry(l.first_brick + i))) ids.push_back(BrickId(l.first_brick + i));
  }
  return ids;
}

BrickId TopBrick(const BrickStore& s) { return BrickId(s.level(s.level_count() - 1).first_brick); }

std::vector<BrickRequest> Visible(const std::vector<BrickId>& ids) {
  std::vector<BrickRequest> r;
  for (size_t i = 0; i < ids.size(); ++i)
    r.push_back({ids[i], BrickPriority::kVisible, float(ids.size() - i)});
  return r;
}

std::unique_ptr<BrickCache> MakeCache(std::shared_ptr<const BrickStore> store, size_t budget,
                                      int workers = 2) {
  auto c = BrickCache::Create(std::move(store), {.ram_budget_bytes = budget, .workers = workers});
  EXPECT_TRUE(c.ok()) << c.status().ToString();
  return c.ok() ? std::move(c).value() : nullptr;
}

TEST(BrickCache, OptionsCheckNamesTheField) {
  EXPECT_NE(BrickCacheOptions{.ram_budget_bytes = 0}.Check().message().find("ram_budget_bytes"),
            std::string::npos);
  EXPECT_EQ(BrickCacheOptions{.workers = 0}.Check().message(), "workers: 0 is not in [1, 64]");
  EXPECT_EQ(BrickCacheOptions{.workers = 65}.Check().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(BrickCacheOptions{}.Check().ok());
}

TEST(BrickCache, EveryRequestedBrickArrivesAndEqualsTheStore) {
  TempDir dir;
  auto store = Open(WritePattern(dir, "p.cvbs"));
  ASSERT_NE(store, nullptr);
  auto cache = MakeCache(store, size_t(64) << 20);
  ASSERT_NE(cache, nullptr);
  // The coarsest level is resident from the start and is the first arrival.
  const BrickId top = TopBrick(*store);
  EXPECT_TRUE(cache->resident(top));
  std::vector<BrickId> wanted = PayloadBricks(*store, 0);
  const std::vector<BrickId> l1 = PayloadBricks(*store, 1);
  wanted.insert(wanted.end(), l1.begin(), l1.end());
  ASSERT_EQ(wanted.size(), 60u + 12u);  // grids 5x4x3 and 3x2x2
  cache->Request(Visible(wanted));
  ASSERT_TRUE(cache->WaitIdle(kWait));

  std::vector<uint8_t> want;
  for (BrickId id : wanted) {
    std::shared_ptr<const BrickData> b = cache->Get(id);
    ASSERT_NE(b, nullptr) << "brick " << id;
    EXPECT_EQ(b->id, id);
    const BrickEntry& e = store->entry(id);
    ASSERT_TRUE(store->ReadBrick(e.level, int(e.x), int(e.y), int(e.z), &want).ok());
    EXPECT_EQ(b->voxels, want) << "brick " << id;
  }
  std::vector<BrickId> arrivals;
  cache->TakeArrivals(&arrivals);
  std::multiset<BrickId> got(arrivals.begin(), arrivals.end());
  std::set<BrickId> expected(wanted.begin(), wanted.end());
  expected.insert(top);
  EXPECT_EQ(got.size(), expected.size());  // each once
  EXPECT_EQ(std::set<BrickId>(arrivals.begin(), arrivals.end()), expected);
  arrivals.clear();
  cache->TakeArrivals(&arrivals);
  EXPECT_TRUE(arrivals.empty());

  const BrickCacheStats s = cache->stats();
  EXPECT_EQ(s.loaded, expected.size());
  EXPECT_EQ(s.ram_bricks, expected.size());
  EXPECT_EQ(s.wanted, wanted.size());
  EXPECT_EQ(s.wanted_missing, 0u);
  EXPECT_EQ(s.decoded_bytes, expected.size() * store->brick_raw_bytes());
  EXPECT_EQ(s.ram_bytes, expected.size() * BrickCache::BrickBytes(*store));
  EXPECT_GT(s.read_bytes, 0u);
  EXPECT_GT(s.decode_mb_per_s(), 0);
  EXPECT_EQ(s.evicted, 0u);
}

TEST(BrickCache, RamNeverExceedsTheBudget) {
  TempDir dir;
  auto store = Open(WriteProcedural(dir));
  ASSERT_NE(store, nullptr);
  const size_t brick = BrickCache::BrickBytes(*store);
  const size_t budget = 5 * brick + brick / 2;  // the pinned top and 4 more
  auto cache = MakeCache(store, budget, 3);
  ASSERT_NE(cache, nullptr);
  const std::vector<BrickId> l0 = PayloadBricks(*store, 0);
  ASSERT_GT(l0.size(), 40u);
  // Ever-changing wanted lists much larger than the budget.
  for (size_t round = 0; round < 8; ++round) {
    std::vector<BrickId> wanted;
    for (size_t i = 0; wanted.size() < 30; ++i) {
      const BrickId id = l0[(round * 11 + i) % l0.size()];
      if (std::find(wanted.begin(), wanted.end(), id) == wanted.end()) wanted.push_back(id);
    }
    cache->Request(Visible(wanted));
    ASSERT_TRUE(cache->WaitIdle(kWait));
    const BrickCacheStats s = cache->stats();
    EXPECT_LE(s.ram_bytes, budget);
    EXPECT_LE(s.ram_bricks, 5u);
    // The most wanted bricks that fit are the resident ones.
    for (size_t i = 0; i < 4; ++i) EXPECT_TRUE(cache->resident(wanted[i])) << round << " " << i;
  }
  const BrickCacheStats s = cache->stats();
  EXPECT_LE(s.ram_peak_bytes, budget);
  EXPECT_GT(s.evicted, 0u);
  EXPECT_EQ(s.wanted_missing, 26u);
}

TEST(BrickCache, EvictsTheLeastRecentlyUsed) {
  TempDir dir;
  auto store = Open(WritePattern(dir, "p.cvbs"));
  ASSERT_NE(store, nullptr);
  // Room for the pinned top brick and K = 2 more.
  auto cache = MakeCache(store, 3 * BrickCache::BrickBytes(*store));
  ASSERT_NE(cache, nullptr);
  const std::vector<BrickId> l0 = PayloadBricks(*store, 0);
  const BrickId a = l0[0], b = l0[1], c = l0[2];
  cache->Request(Visible({a}));
  ASSERT_TRUE(cache->WaitIdle(kWait));
  cache->Request(Visible({b}));  // a is no longer wanted, but loaded first
  ASSERT_TRUE(cache->WaitIdle(kWait));
  ASSERT_TRUE(cache->resident(a));
  ASSERT_TRUE(cache->resident(b));
  EXPECT_NE(cache->Get(a), nullptr);  // a used after b: b is the oldest use
  cache->Request(Visible({c}));
  ASSERT_TRUE(cache->WaitIdle(kWait));
  EXPECT_TRUE(cache->resident(c));
  EXPECT_TRUE(cache->resident(a));
  EXPECT_FALSE(cache->resident(b));
  EXPECT_EQ(cache->Get(b), nullptr);
  EXPECT_TRUE(cache->resident(TopBrick(*store)));
  EXPECT_EQ(cache->stats().evicted, 1u);
}

TEST(BrickCache, NeverEvictsABrickWantedAhead) {
  TempDir dir;
  auto store = Open(WritePattern(dir, "p.cvbs"));
  ASSERT_NE(store, nullptr);
  auto cache = MakeCache(store, 3 * BrickCache::BrickBytes(*store));
  ASSERT_NE(cache, nullptr);
  const std::vector<BrickId> l0 = PayloadBricks(*store, 0);
  const BrickId a = l0[0], b = l0[1], c = l0[2];
  cache->Request({{a, BrickPriority::kVisible, 2},
                  {b, BrickPriority::kVisible, 1},
                  {c, BrickPriority::kVisible, std::nanf("")}});  // NaN sorts last: no room
  ASSERT_TRUE(cache->WaitIdle(kWait));
  EXPECT_TRUE(cache->resident(a));
  EXPECT_TRUE(cache->resident(b));
  EXPECT_FALSE(cache->resident(c));
  // c is wanted behind both (prefetch): it waits, they stay.
  cache->Request({{c, BrickPriority::kPrefetch, 100},
                  {a, BrickPriority::kVisible, 2},
                  {b, BrickPriority::kVisible, 1}});
  ASSERT_TRUE(cache->WaitIdle(kWait));
  EXPECT_TRUE(cache->resident(a));
  EXPECT_TRUE(cache->resident(b));
  EXPECT_FALSE(cache->resident(c));
  EXPECT_EQ(cache->stats().wanted_missing, 1u);
  // Now c leads: it takes the place of the least wanted, b (kRecent).
  cache->Request({{b, BrickPriority::kRecent, 9},
                  {a, BrickPriority::kVisible, 2},
                  {c, BrickPriority::kVisible, 5}});
  ASSERT_TRUE(cache->WaitIdle(kWait));
  EXPECT_TRUE(cache->resident(c));
  EXPECT_TRUE(cache->resident(a));
  EXPECT_FALSE(cache->resident(b));
}

TEST(BrickCache, CoarsestLevelStaysUnderPressure) {
  TempDir dir;
  auto store = Open(WriteProcedural(dir));
  ASSERT_NE(store, nullptr);
  const BrickId top = TopBrick(*store);
  ASSERT_TRUE(HasPayload(store->entry(top)));
  // Room for the top brick and one more: every request evicts.
  auto cache = MakeCache(store, 2 * BrickCache::BrickBytes(*store));
  ASSERT_NE(cache, nullptr);
  const std::vector<BrickId> l0 = PayloadBricks(*store, 0);
  for (size_t i = 0; i < 10; ++i) {
    cache->Request(Visible({l0[i]}));
    ASSERT_TRUE(cache->WaitIdle(kWait));
    EXPECT_TRUE(cache->resident(l0[i]));
    EXPECT_TRUE(cache->resident(top));
  }
  // Even asked for nothing else, and with the top brick unwanted and oldest.
  EXPECT_EQ(cache->stats().evicted, 9u);
  EXPECT_NE(cache->Get(top), nullptr);
}

TEST(BrickCache, BudgetBelowTheCoarsestLevelIsRefused) {
  TempDir dir;
  auto store = Open(WritePattern(dir, "p.cvbs"));
  ASSERT_NE(store, nullptr);
  // One top brick: 18^3 voxels and its two block ranges (N = 16: 2^3 blocks).
  const size_t need = BrickCache::BrickBytes(*store);
  ASSERT_EQ(need, 18u * 18 * 18 + 4 * 8);
  auto c = BrickCache::Create(store, {.ram_budget_bytes = need - 1});
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(c.status().message(), store->path() + ": ram budget " + std::to_string(need - 1) +
                                      " bytes is smaller than the coarsest level (" +
                                      std::to_string(need) + " bytes needed)");
  EXPECT_TRUE(BrickCache::Create(store, {.ram_budget_bytes = need}).ok());
}

std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(BrickCache, CorruptedBrickIsReportedOnceAndOthersArrive) {
  TempDir dir;
  const std::string path = WritePattern(dir, "flip.cvbs");
  BrickId bad = 0;
  {
    auto s = Open(path);
    ASSERT_NE(s, nullptr);
    const BrickEntry* e = s->Info(0, 3, 2, 1);
    ASSERT_NE(e, nullptr);
    ASSERT_GT(e->compressed_bytes, 10u);
    bad = BrickId(s->level(0).first_brick + 3 + 5 * (2 + 4 * 1));
    ASSERT_EQ(&s->entry(bad), e);
    std::string bytes = ReadAll(path);
    bytes[e->offset + e->compressed_bytes / 2] ^= 0x40;
    std::ofstream(path, std::ios::binary | std::ios::trunc)
        .write(bytes.data(), std::streamsize(bytes.size()));
  }
  auto store = Open(path);  // the index is intact
  ASSERT_NE(store, nullptr);
  auto cache = MakeCache(store, size_t(16) << 20);
  ASSERT_NE(cache, nullptr);
  const std::vector<BrickId> l0 = PayloadBricks(*store, 0);
  cache->Request(Visible(l0));
  ASSERT_TRUE(cache->WaitIdle(kWait));
  std::vector<Status> f = cache->TakeFailures();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].code(), StatusCode::kDataLoss);
  EXPECT_EQ(f[0].message(), path + ": brick (level 0, 3, 2, 1): checksum mismatch");
  EXPECT_TRUE(cache->failed(bad));
  EXPECT_EQ(cache->Get(bad), nullptr);
  for (BrickId id : l0) {
    if (id != bad) {
      EXPECT_TRUE(cache->resident(id)) << id;
    }
  }
  // Asked again: never retried, never reported again.
  cache->Request(Visible(l0));
  ASSERT_TRUE(cache->WaitIdle(kWait));
  EXPECT_TRUE(cache->TakeFailures().empty());
  const BrickCacheStats s = cache->stats();
  EXPECT_EQ(s.failed, 1u);
  EXPECT_EQ(s.wanted, l0.size() - 1);
  EXPECT_EQ(s.loaded, l0.size() - 1 + 1);  // + the top brick
}

TEST(BrickCache, BlackAndWhiteRequestsAreIgnored) {
  TempDir dir;
  auto store = Open(WriteProcedural(dir));
  ASSERT_NE(store, nullptr);
  std::vector<BrickId> black, white;
  for (uint64_t i = 0; i < store->brick_count(); ++i) {
    const BrickEntry& e = store->entry(i);
    if (e.flags & kBrickWhite) white.push_back(BrickId(i));
    if (e.flags & kBrickBlack) black.push_back(BrickId(i));
  }
  ASSERT_FALSE(black.empty());
  ASSERT_FALSE(white.empty());
  auto cache = MakeCache(store, size_t(16) << 20);
  ASSERT_NE(cache, nullptr);
  std::vector<BrickId> both = black;
  both.insert(both.end(), white.begin(), white.end());
  std::vector<BrickRequest> r = Visible(both);
  r.push_back({BrickId(store->brick_count()), BrickPriority::kVisible, 1});  // out of range
  cache->Request(r);
  ASSERT_TRUE(cache->WaitIdle(kWait));
  const BrickCacheStats s = cache->stats();
  EXPECT_EQ(s.wanted, 0u);
  EXPECT_EQ(s.loaded, 1u);  // the top brick only
  for (BrickId id : both) EXPECT_EQ(cache->Get(id), nullptr);
}

TEST(BrickCache, DestructionWithWorkPendingJoins) {
  TempDir dir;
  auto store = Open(WriteProcedural(dir));
  ASSERT_NE(store, nullptr);
  std::vector<BrickId> all;
  for (int l = 0; l < store->level_count(); ++l) {
    const std::vector<BrickId> ids = PayloadBricks(*store, l);
    all.insert(all.end(), ids.begin(), ids.end());
  }
  for (int round = 0; round < 5; ++round) {
    auto cache = MakeCache(store, 3 * BrickCache::BrickBytes(*store) * (round + 1), 4);
    ASSERT_NE(cache, nullptr);
    cache->Request(Visible(all));
    cache->Get(all[0]);
    // Destroyed while the workers decode and evict.
  }
  EXPECT_EQ(store.use_count(), 1);  // the caches released the store
}

}  // namespace
}  // namespace cvbar
