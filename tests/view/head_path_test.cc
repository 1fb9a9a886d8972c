// The orbit head path (client/view/head_path.h): periodic, in front of the
// canvas within its stated extent, and continuous between frames.
#include "client/view/head_path.h"

#include <gtest/gtest.h>

namespace cvbar {
namespace {

TEST(HeadPath, OrbitIsPeriodicAndInItsBox) {
  for (int f = 0; f < kOrbitPeriodFrames; ++f) {
    const Eigen::Vector3d p = OrbitHeadAtFrame(f);
    EXPECT_EQ(p, OrbitHeadAtFrame(f + kOrbitPeriodFrames)) << f;
    EXPECT_LE(std::abs(p.x()), 0.12 + 1e-12);
    EXPECT_LE(std::abs(p.y()), 0.04 + 1e-12);
    EXPECT_GE(p.z(), 0.55 - 1e-12);
    EXPECT_LE(p.z(), 0.65 + 1e-12);
  }
  EXPECT_NEAR((OrbitHeadAtFrame(0) - Eigen::Vector3d(0, 0, 0.65)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((OrbitHeadAtFrame(60) - Eigen::Vector3d(0.12, 0, 0.6)).norm(), 0.0, 1e-12);
}

TEST(HeadPath, OrbitIsContinuousBetweenFrames) {
  // Between two frames the path is within a few micrometres of their midpoint
  // (curvature over 1/240 of a period).
  for (int f = 0; f < kOrbitPeriodFrames; f += 7) {
    const Eigen::Vector3d mid = 0.5 * (OrbitHeadAtFrame(f) + OrbitHeadAtFrame(f + 1));
    const double step = (OrbitHeadAtFrame(f + 1) - OrbitHeadAtFrame(f)).norm();
    EXPECT_LT((OrbitHeadAtFrame(f + 0.5) - mid).norm(), 0.02 * step) << f;
  }
}

}  // namespace
}  // namespace cvbar
