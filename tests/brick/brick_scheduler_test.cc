// BrickScheduler, the outer strategy, without Vulkan: a 64^3 store (N = 8,
// levels 0..3) placed in front of the default 0.4 x 0.3 m canvas and seen
// by a low-resolution rig (32 x 24 px per eye: 12.5 mm pixels), so the
// screen-space error spreads over the levels at table-top distances. The
// expected levels come from the header's formula, computed here on its own.
#include "client/brick/brick_scheduler.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "client/brick/brick_writer.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::TempDir;

constexpr int kDim = 64, kN = 8, kGrid = kDim / kN;
constexpr double kScale = 2.0;  // 1 mm voxels placed at 2 mm: a 0.128 m box

// Voxels 40 (x < 32) and 200 (x >= 32), a little texture; every brick keeps
// its payload (black 0, white 1).
std::shared_ptr<const BrickStore> WriteStore(const TempDir& dir) {
  Volume v;
  v.dims = {kDim, kDim, kDim};
  for (int z = 0; z < kDim; ++z)
    for (int y = 0; y < kDim; ++y)
      for (int x = 0; x < kDim; ++x)
        v.voxels.push_back(uint8_t((x < 32 ? 40 : 200) + (x * 7 + y * 13 + z * 3) % 5));
  v.source = "halves";
  BrickWriterOptions o;
  o.brick_edge = kN;
  o.black = 0;
  o.white = 1;
  const std::string path = dir / "halves.cvbs";
  auto src = MakeVolumeSource(std::move(v));
  EXPECT_TRUE(WriteBrickStore(*src, path, o).ok());
  auto s = BrickStore::Open(path);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::shared_ptr<const BrickStore>(std::move(s).value()) : nullptr;
}

VolumeInfo Info(const BrickStore& s) {
  VolumeInfo info;
  info.dims = s.dims();
  info.spacing_m = Eigen::Vector3d(s.header().spacing_m);
  return info;
}

VolumePlacement At(double x, double y, double z) {
  VolumePlacement p;
  p.center_in_world = {x, y, z};
  p.scale = kScale;
  return p;
}

StereoRigOptions Rig() {
  StereoRigOptions rig;
  rig.width_px = 32;
  rig.height_px = 24;
  return rig;
}

StereoFrame Frame(const Eigen::Vector3d& head, int64_t t_ns = 0) {
  StereoFrame f;
  EXPECT_TRUE(UpdateStereoFrame(Rig(), head, Eigen::Quaterniond::Identity(), &f).ok());
  f.t_pose_ns = t_ns;
  return f;
}

BrickId Id(const BrickStore& s, int level, int x, int y, int z) {
  const LevelEntry& l = s.level(level);
  return BrickId(l.first_brick + x + l.grid[0] * (y + l.grid[1] * z));
}

int Level0(int bx, int by, int bz) { return bx + kGrid * (by + kGrid * bz); }

// The level the header's formula gives level-0 brick b: walking down from
// the coarsest level, the first whose voxel (voxel_m * 2^L) seen from the
// brick's ancestor box's nearest point spans at most pixel_error pixels
// (pixel_m * stride / eye_distance) for both eyes. The box is axis-aligned
// here: index axes are world axes, texture 0..1 spans the placed box.
int ExpectedLevel(const StereoFrame& f, const VolumePlacement& p, int stride, double pixel_error,
                  int bx, int by, int bz) {
  const double voxel_m = 0.001 * kScale;
  const Eigen::Vector3d box_lo = p.center_in_world - Eigen::Vector3d::Constant(kDim * voxel_m / 2);
  for (int level = 3; level >= 0; --level) {
    const int s = 1 << level;
    const Eigen::Vector3d a(bx / s, by / s, bz / s);
    const Eigen::Vector3d lo = box_lo + a * (kN * s * voxel_m);
    const Eigen::Vector3d hi = (lo + Eigen::Vector3d::Constant(kN * s * voxel_m))
                                   .cwiseMin(box_lo + Eigen::Vector3d::Constant(kDim * voxel_m));
    double err = 0;
    for (const Viewport& vp : f.viewports) {
      const Eigen::Vector3d eye = vp.frustum.eye_in_world;
      const double r = (eye - eye.cwiseMax(lo).cwiseMin(hi)).norm();
      const double pixel_rad = vp.canvas.width() / vp.width_px * stride / vp.frustum.eye_distance;
      err = std::max(err, voxel_m * s / r / pixel_rad);
    }
    if (err <= pixel_error || level == 0) return level;
  }
  return 0;
}

int Count(const std::vector<BrickRequest>& r, BrickPriority tier) {
  return int(
      std::count_if(r.begin(), r.end(), [&](const BrickRequest& q) { return q.tier == tier; }));
}
const BrickRequest* Find(const std::vector<BrickRequest>& r, BrickId id) {
  for (const BrickRequest& q : r)
    if (q.id == id) return &q;
  return nullptr;
}

TEST(BrickScheduler, OptionsCheckNamesTheField) {
  EXPECT_NE(BrickSchedulerOptions{.pixel_error = 0}.Check().message().find("pixel_error"),
            std::string::npos);
  EXPECT_NE(BrickSchedulerOptions{.predict_s = -1}.Check().message().find("predict_s"),
            std::string::npos);
  EXPECT_EQ(BrickSchedulerOptions{.recent_frames = -2}.Check().message(),
            "recent_frames: -2 is < 0");
  EXPECT_TRUE(BrickSchedulerOptions{}.Check().ok());
}

TEST(BrickScheduler, FarVolumeWantsOnlyTheCoarsestLevel) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  ASSERT_EQ(store->level_count(), 4);
  BrickScheduler sched(*store, {});
  ASSERT_EQ(sched.wanted_level().size(), size_t(kGrid * kGrid * kGrid));
  EXPECT_TRUE(std::all_of(sched.wanted_level().begin(), sched.wanted_level().end(),
                          [](int8_t l) { return l == -1; }));
  const StereoFrame f = Frame({0, 0, 0.6});
  const VolumePlacement p = At(0, 0, -2.0);  // 2.5 m from the eyes
  ASSERT_EQ(ExpectedLevel(f, p, 1, 1.0, 3, 3, 7), 3);
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), p, 1, {}, &out);
  for (int8_t l : sched.wanted_level()) EXPECT_EQ(l, 3);
  ASSERT_EQ(Count(out, BrickPriority::kVisible), 1);
  const BrickRequest* top = Find(out, Id(*store, 3, 0, 0, 0));
  ASSERT_NE(top, nullptr);
  EXPECT_EQ(top->tier, BrickPriority::kVisible);
  // Prefetch: the next finer level, all 8 children of the leaf.
  EXPECT_EQ(Count(out, BrickPriority::kPrefetch), 8);
  for (int k = 0; k < 8; ++k) {
    const BrickRequest* c = Find(out, Id(*store, 2, k & 1, k >> 1 & 1, k >> 2));
    ASSERT_NE(c, nullptr) << k;
    EXPECT_EQ(c->tier, BrickPriority::kPrefetch);
    EXPECT_LT(c->score, top->score);
  }
}

TEST(BrickScheduler, CloseVolumeWantsLevel0NearTheEyes) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {});
  const StereoFrame f = Frame({0, 0, 0.6});
  const VolumePlacement p = At(0, 0, 0.35);  // front face 0.186 m from the eyes
  // The physics: the front brick needs full resolution, the back one not.
  const int front = ExpectedLevel(f, p, 1, 1.0, 3, 3, 7);
  const int back = ExpectedLevel(f, p, 1, 1.0, 3, 3, 0);
  ASSERT_EQ(front, 0);
  ASSERT_GE(back, 1);
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), p, 1, {}, &out);
  EXPECT_EQ(sched.wanted_level()[Level0(3, 3, 7)], front);
  EXPECT_EQ(sched.wanted_level()[Level0(3, 3, 0)], back);
  const BrickRequest* r = Find(out, Id(*store, 0, 3, 3, 7));
  ASSERT_NE(r, nullptr);
  EXPECT_EQ(r->tier, BrickPriority::kVisible);
  // Every visible request is the leaf that wanted_level says.
  for (const BrickRequest& q : out) {
    if (q.tier != BrickPriority::kVisible) continue;
    const BrickEntry& e = store->entry(q.id);
    const int s = 1 << e.level;
    EXPECT_EQ(sched.wanted_level()[Level0(e.x * s, e.y * s, e.z * s)], e.level) << q.id;
  }
  // Twice the pixel stride (half the resolution): no finer anywhere.
  std::vector<int8_t> fine = sched.wanted_level();
  sched.Plan(f, Info(*store), p, 2, {}, &out);
  EXPECT_EQ(sched.wanted_level()[Level0(3, 3, 0)], ExpectedLevel(f, p, 2, 1.0, 3, 3, 0));
  for (size_t i = 0; i < fine.size(); ++i) EXPECT_GE(sched.wanted_level()[i], fine[i]) << i;
}

// A view that needs more bricks than max_visible_bricks settles on a larger
// pixel error whose leaves fit; without the limit it keeps the option's.
TEST(BrickScheduler, VisibleSetIsFittedToTheBudget) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  const StereoFrame f = Frame({0, 0, 0.6});
  const VolumePlacement p = At(0, 0, 0.35);
  std::vector<BrickRequest> out;
  BrickScheduler free_sched(*store, {});
  free_sched.Plan(f, Info(*store), p, 1, {}, &out);
  const int unlimited = Count(out, BrickPriority::kVisible);
  EXPECT_EQ(free_sched.effective_pixel_error(), 1.0);
  ASSERT_GT(unlimited, 8);
  BrickSchedulerOptions o;
  o.max_visible_bricks = size_t(unlimited / 3);
  BrickScheduler sched(*store, o);
  sched.Plan(f, Info(*store), p, 1, {}, &out);
  EXPECT_LE(Count(out, BrickPriority::kVisible), unlimited / 3);
  EXPECT_GT(Count(out, BrickPriority::kVisible), 0);
  EXPECT_GT(sched.effective_pixel_error(), 1.0);
  // The front brick, level 0 without the limit, is now coarser.
  EXPECT_GT(sched.wanted_level()[Level0(3, 3, 7)], free_sched.wanted_level()[Level0(3, 3, 7)]);
}

TEST(BrickScheduler, MovingTheHeadCloserRefines) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {});
  const VolumePlacement p = At(0, 0, 0.2);  // in front of the canvas
  const StereoFrame far = Frame({0, 0, 0.6}), near = Frame({0, 0, 0.35});
  const int want_far = ExpectedLevel(far, p, 1, 1.0, 3, 3, 7);
  const int want_near = ExpectedLevel(near, p, 1, 1.0, 3, 3, 7);
  ASSERT_LT(want_near, want_far);
  std::vector<BrickRequest> out;
  sched.Plan(far, Info(*store), p, 1, {}, &out);
  EXPECT_EQ(sched.wanted_level()[Level0(3, 3, 7)], want_far);
  sched.Plan(near, Info(*store), p, 1, {}, &out);
  EXPECT_EQ(sched.wanted_level()[Level0(3, 3, 7)], want_near);
  EXPECT_EQ(sched.wanted_level()[Level0(4, 4, 7)], ExpectedLevel(near, p, 1, 1.0, 4, 4, 7));
}

TEST(BrickScheduler, BricksOutsideBothFrustaAreNotWanted) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {});
  const StereoFrame f = Frame({0, 0, 0.6});
  // Box x in [0.076, 0.204] m. The right eye (x 0.032) sees through the
  // canvas edge x = 0.2 no further right than x = 0.12 anywhere in the box's
  // depth (z 0.286..0.414); the left eye less. Bricks bx >= 4 start at 0.14.
  const VolumePlacement p = At(0.14, 0, 0.35);
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), p, 1, {}, &out);
  for (int bz = 0; bz < kGrid; ++bz)
    for (int by = 0; by < kGrid; ++by) {
      for (int bx = 4; bx < kGrid; ++bx)
        EXPECT_EQ(sched.wanted_level()[Level0(bx, by, bz)], -1) << bx << by << bz;
    }
  EXPECT_GE(sched.wanted_level()[Level0(0, 3, 7)], 0);
  for (const BrickRequest& q : out) {
    const BrickEntry& e = store->entry(q.id);
    if (q.tier == BrickPriority::kVisible) {
      EXPECT_LT(e.x << e.level, 4u) << q.id;
    }
  }
  // Entirely out of view: nothing at all.
  sched.Plan(f, Info(*store), At(1.5, 0, 0.35), 1, {}, &out);
  EXPECT_EQ(Count(out, BrickPriority::kVisible), 0);
  EXPECT_EQ(Count(out, BrickPriority::kPrefetch), 0);
  EXPECT_TRUE(std::all_of(sched.wanted_level().begin(), sched.wanted_level().end(),
                          [](int8_t l) { return l == -1; }));
}

TEST(BrickScheduler, TransferFunctionHidesBricksByTheirRange) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {});
  EXPECT_TRUE(sched.visible_under_tf(Id(*store, 0, 0, 0, 0)));  // no tf yet: all visible
  // Clear below 0.5 (value 127): the 40s are hidden, the 200s shown.
  const TransferFunction tf = TransferFunction::Ramp(0.5, 1.0, 0.5);
  ASSERT_EQ(tf.MaxAlpha(40, 44), 0.0f);
  sched.SetTransferFunction(tf);
  for (int bx = 0; bx < kGrid; ++bx) {
    // Brick bx stores voxels [8bx - 1, 8bx + 9): all below 32 for bx <= 2.
    EXPECT_EQ(sched.visible_under_tf(Id(*store, 0, bx, 5, 2)), bx >= 3) << bx;
  }
  EXPECT_TRUE(sched.visible_under_tf(Id(*store, 3, 0, 0, 0)));
  const StereoFrame f = Frame({0, 0, 0.6});
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), At(0, 0, 0.35), 1, {}, &out);
  ASSERT_FALSE(out.empty());
  for (const BrickRequest& q : out) {
    EXPECT_TRUE(sched.visible_under_tf(q.id)) << q.id;
    const BrickEntry& e = store->entry(q.id);
    if (e.level == 0) {
      EXPECT_GE(e.x, 3u) << q.id;
    }
  }
  // Level-1 brick 0 (level-0 voxels up to 17 with its border) is hidden too,
  // so nothing covers level-0 bricks 0 and 1; brick 2 may be drawn by its
  // visible level-1 parent.
  for (int bz = 0; bz < kGrid; ++bz)
    for (int by = 0; by < kGrid; ++by)
      for (int bx = 0; bx <= 1; ++bx)
        EXPECT_EQ(sched.wanted_level()[Level0(bx, by, bz)], -1) << bx << by << bz;
  EXPECT_EQ(sched.wanted_level()[Level0(4, 3, 7)], 0);
}

TEST(BrickScheduler, MissesAreVisible) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {});
  const StereoFrame f = Frame({0, 0, 0.6});
  const BrickId miss = Id(*store, 0, 4, 4, 7);
  const BrickId bogus = BrickId(store->brick_count() + 5);
  const std::vector<BrickId> misses = {miss, bogus};
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), At(0, 0, -2.0), 1, misses, &out);  // far: the walk wants level 3
  const BrickRequest* r = Find(out, miss);
  ASSERT_NE(r, nullptr);
  EXPECT_EQ(r->tier, BrickPriority::kVisible);
  EXPECT_EQ(Find(out, bogus), nullptr);
  EXPECT_EQ(Count(out, BrickPriority::kVisible), 2);  // the top brick and the miss
}

TEST(BrickScheduler, RecentKeepsLastFramesBricksAfterTheViewTurnsAway) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  BrickScheduler sched(*store, {.recent_frames = 3});
  const StereoFrame f = Frame({0, 0, 0.6});
  std::vector<BrickRequest> out;
  sched.Plan(f, Info(*store), At(0, 0, 0.35), 1, {}, &out);
  std::vector<BrickId> seen;
  for (const BrickRequest& q : out)
    if (q.tier == BrickPriority::kVisible) seen.push_back(q.id);
  ASSERT_GT(seen.size(), 4u);
  EXPECT_EQ(Count(out, BrickPriority::kRecent), 0);
  // The volume leaves the view (as if the head turned away).
  for (int frame = 1; frame <= 4; ++frame) {
    sched.Plan(f, Info(*store), At(1.5, 0, 0.35), 1, {}, &out);
    if (frame <= 3) {
      ASSERT_EQ(out.size(), seen.size()) << frame;
      for (BrickId id : seen) {
        const BrickRequest* r = Find(out, id);
        ASSERT_NE(r, nullptr);
        EXPECT_EQ(r->tier, BrickPriority::kRecent);
        EXPECT_EQ(r->score, float(3 - frame));
      }
    } else {
      EXPECT_TRUE(out.empty());  // older than recent_frames
    }
  }
}

TEST(BrickScheduler, PredictedHeadPrefetchesBricksComingIntoView) {
  TempDir dir;
  auto store = WriteStore(dir);
  ASSERT_NE(store, nullptr);
  const VolumePlacement p = At(0.14, 0, 0.35);  // bx >= 4 out of view (above)
  auto entering = [&](const std::vector<BrickRequest>& out, BrickPriority tier) {
    int n = 0;
    for (const BrickRequest& q : out) {
      const BrickEntry& e = store->entry(q.id);
      n += q.tier == tier && (e.x << e.level) >= 4;
    }
    return n;
  };
  for (double predict_s : {0.0, 1.0}) {
    BrickScheduler sched(*store, {.predict_s = predict_s});
    std::vector<BrickRequest> out;
    sched.Plan(Frame({0, 0, 0.6}, 1'000'000'000), Info(*store), p, 1, {}, &out);
    // 0.2 m/s to the right: in a second the eyes are 0.2 m further right,
    // and see the right part of the box.
    sched.Plan(Frame({0.02, 0, 0.6}, 1'100'000'000), Info(*store), p, 1, {}, &out);
    EXPECT_EQ(entering(out, BrickPriority::kVisible), 0);
    if (predict_s == 0) {
      EXPECT_EQ(entering(out, BrickPriority::kPrefetch), 0);
    } else {
      EXPECT_GT(entering(out, BrickPriority::kPrefetch), 0);
    }
  }
}

}  // namespace
}  // namespace cvbar
