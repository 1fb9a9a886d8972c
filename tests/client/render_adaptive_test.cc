// The adaptive sampling rule: coarser when slow, finer when there is room,
// with hysteresis so a frame time near the budget does not flap.
#include <gtest/gtest.h>

#include "client/render/dvr_stage.h"

namespace cvbar {
namespace {

// Frame time of a renderer whose cost is `fine_s` at step 1 and scales as 1 / step.
double TimeAt(double fine_s, double step) { return fine_s / step; }

TEST(AdaptiveSampling, GoesCoarserOnlyAfterConsecutiveSlowFrames) {
  AdaptiveSampling a({.target_fps = 20, .slow_frames = 2, .fast_frames = 8});
  EXPECT_EQ(a.step(), 1.0);
  EXPECT_EQ(a.Observe(0.06), 1.0);  // one slow frame: not yet
  EXPECT_EQ(a.Observe(0.04), 1.0);  // fast again: the count restarts
  EXPECT_EQ(a.Observe(0.06), 1.0);
  EXPECT_EQ(a.Observe(0.06), 1.5);  // second slow frame in a row
  for (int i = 0; i < 20; ++i) a.Observe(1.0);
  EXPECT_EQ(a.step(), 4.0);  // saturates at the coarsest level
  EXPECT_EQ(a.frames_at_level()[0], 4);
}

TEST(AdaptiveSampling, SettlesOnTheFinestStepThatHoldsTheRate) {
  // 0.1 s at step 1: step 2 gives 0.05 s (exactly 20/s), step 3 0.033 s.
  AdaptiveSampling a({.target_fps = 20});
  double step = a.step();
  for (int f = 0; f < 200; ++f) step = a.Observe(TimeAt(0.1, step) * 1.02);
  // Step 2 is just too slow (0.051 s), step 3 fits, and going back to 2
  // would not leave the headroom: it stays at 3 without flapping.
  EXPECT_EQ(step, 3.0);
  int changes = 0;
  for (int f = 0; f < 200; ++f) {
    const double before = step;
    step = a.Observe(TimeAt(0.1, step) * 1.02);
    changes += step != before;
  }
  EXPECT_EQ(changes, 0);
}

TEST(AdaptiveSampling, RaisesTheSamplingBackWhenThereIsRoom) {
  AdaptiveSampling a({.target_fps = 20, .slow_frames = 1, .fast_frames = 4});
  for (int i = 0; i < 10; ++i) a.Observe(0.2);
  EXPECT_EQ(a.step(), 4.0);
  // The scene got cheap: 0.01 s at step 1. At step 4 that is 0.0025 s.
  double step = a.step();
  for (int f = 0; f < 3; ++f) step = a.Observe(TimeAt(0.01, step));
  EXPECT_EQ(step, 4.0) << "finer only after fast_frames frames with room";
  for (int f = 0; f < 40; ++f) step = a.Observe(TimeAt(0.01, step));
  EXPECT_EQ(step, 1.0);
}

}  // namespace
}  // namespace cvbar
