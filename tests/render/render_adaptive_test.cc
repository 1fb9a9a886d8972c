// The adaptive sampling rule: coarser when slow (step, then resolution),
// finer when there is room, with hysteresis so a frame time near the budget
// does not flap.
#include <gtest/gtest.h>

#include "client/render/dvr_stage.h"

namespace cvbar {
namespace {

// Frame time of a renderer costing `fine_s` at the finest level, scaling as
// 1 / (step * stride^2) like the rule's model.
double TimeAt(double fine_s, const AdaptiveSampling& a) {
  return fine_s / (a.step() * a.stride() * a.stride());
}

TEST(AdaptiveSampling, GoesCoarserOnlyAfterConsecutiveSlowFrames) {
  AdaptiveSampling a(
      {.target_fps = 20, .slow_frames = 2, .fast_frames = 8, .start_from_model = false});
  EXPECT_EQ(a.step(), 1.0);
  EXPECT_FALSE(a.Observe(0.06));  // one slow frame: not yet
  EXPECT_FALSE(a.Observe(0.04));  // fast again: the count restarts
  EXPECT_FALSE(a.Observe(0.06));
  EXPECT_TRUE(a.Observe(0.06));  // second slow frame in a row
  EXPECT_EQ(a.step(), 1.5);
  EXPECT_EQ(a.stride(), 1);
  // Larger steps first, then a lower internal resolution.
  for (int i = 0; i < 4; ++i) a.Observe(1.0);
  EXPECT_EQ(a.step(), 3.0);
  EXPECT_EQ(a.stride(), 1);
  for (int i = 0; i < 20; ++i) a.Observe(1.0);
  EXPECT_EQ(a.stride(), 4);  // saturates at the coarsest level
  EXPECT_EQ(a.level(), AdaptiveSampling::kLevels - 1);
  EXPECT_EQ(a.frames_at_level()[0], 4);
}

TEST(AdaptiveSampling, TheFirstFramePicksTheStartingLevelFromTheCostModel) {
  // 0.2 s at step 1: a ray's time is 0.18 + 0.82 / step of it, rays fall as
  // 1 / stride^2; the budget of 50 ms needs a quarter of that, and the first
  // level that gives it is (3, 2) (0.453 / 4 = 0.113; (3, 1) is 0.453): there
  // at once, not after 8 slow frames.
  AdaptiveSampling a({.target_fps = 20});
  EXPECT_TRUE(a.Observe(0.2));
  EXPECT_EQ(a.step(), 3.0);
  EXPECT_EQ(a.stride(), 2);
  EXPECT_EQ(a.frames_at_level()[0], 1);
  // A first frame that fits stays at the finest level.
  AdaptiveSampling fast({.target_fps = 20});
  EXPECT_FALSE(fast.Observe(0.04));
  EXPECT_EQ(fast.level(), 0);
  // 0.5 s: a tenth is needed, (3, 3) gives 0.050.
  AdaptiveSampling slower({.target_fps = 20});
  EXPECT_TRUE(slower.Observe(0.5));
  EXPECT_EQ(slower.stride(), 3);
  // 2 s: not even (3, 4) (0.028 for 0.025): the coarsest is the best there is.
  AdaptiveSampling slow({.target_fps = 20});
  EXPECT_TRUE(slow.Observe(2.0));
  EXPECT_EQ(slow.level(), AdaptiveSampling::kLevels - 1);
  // Off: one level at a time, as the seed's rule.
  AdaptiveSampling seed({.target_fps = 20, .start_from_model = false});
  EXPECT_FALSE(seed.Observe(0.2));
  EXPECT_EQ(seed.level(), 0);
}

TEST(AdaptiveSampling, SettlesOnTheFinestLevelThatHoldsTheRate) {
  // 0.1 s at step 1: step 2 gives 0.051 s (just too slow for 20/s), step 3
  // 0.034 s fits, and going back to 2 would not leave the headroom.
  AdaptiveSampling a({.target_fps = 20});
  for (int f = 0; f < 200; ++f) a.Observe(TimeAt(0.102, a));
  EXPECT_EQ(a.step(), 3.0);
  EXPECT_EQ(a.stride(), 1);
  int changes = 0;
  for (int f = 0; f < 200; ++f) changes += a.Observe(TimeAt(0.102, a));
  EXPECT_EQ(changes, 0);
  // A view that costs 8x more needs the resolution lowered too: 0.816 s at
  // step 1 is 0.272 s at step 3, 0.068 at 2 px per ray, 0.030 at 3 px.
  for (int f = 0; f < 200; ++f) a.Observe(TimeAt(0.816, a));
  EXPECT_EQ(a.stride(), 3);
}

TEST(AdaptiveSampling, RaisesTheSamplingBackWhenThereIsRoom) {
  AdaptiveSampling a({.target_fps = 20, .slow_frames = 1, .fast_frames = 4});
  for (int i = 0; i < 10; ++i) a.Observe(0.2);
  EXPECT_EQ(a.level(), AdaptiveSampling::kLevels - 1);
  // The scene got cheap: 0.01 s at the finest level.
  for (int f = 0; f < 3; ++f) a.Observe(TimeAt(0.01, a));
  EXPECT_EQ(a.level(), AdaptiveSampling::kLevels - 1) << "finer only after fast_frames frames";
  for (int f = 0; f < 60; ++f) a.Observe(TimeAt(0.01, a));
  EXPECT_EQ(a.level(), 0);
}

}  // namespace
}  // namespace cvbar
