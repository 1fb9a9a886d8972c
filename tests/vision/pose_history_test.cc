#include "server/vision/pose_history.h"

#include <gtest/gtest.h>

#include <cmath>

namespace cvbar {
namespace {

constexpr int64_t kMs = 1'000'000;

// Truth: moving at v, rotating at w (world frame) from q0, both constant.
const Eigen::Vector3d kX0(0.1, -0.2, 0.5), kV(0.3, 0.1, -0.2), kW(0.2, -1.0, 0.4);
const Eigen::Quaterniond kQ0 = Eigen::Quaterniond(0.8, 0.2, -0.4, 0.1).normalized();

Eigen::Vector3d TruePosition(int64_t t_ns) { return kX0 + kV * (t_ns * 1e-9); }
Eigen::Quaterniond TrueOrientation(int64_t t_ns) {
  const double t = t_ns * 1e-9;
  return Eigen::Quaterniond(Eigen::AngleAxisd(kW.norm() * t, kW.normalized())) * kQ0;
}

PoseSample Sample(int64_t t_ns) {
  PoseSample s;
  s.t_ns = t_ns;
  s.world_from_object.translation = TruePosition(t_ns);
  s.velocity_in_world = kV;
  s.dof = 6;
  s.world_from_object.rotation = TrueOrientation(t_ns);
  s.angular_velocity_in_world = kW;
  return s;
}

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return Eigen::AngleAxisd(a.conjugate() * b).angle();
}

PoseHistory Filled(int from_ms, int to_ms, int step_ms, PoseHistoryOptions options = {}) {
  PoseHistory h(options);
  for (int t = from_ms; t <= to_ms; t += step_ms) EXPECT_TRUE(h.Push(Sample(t * kMs)).ok());
  return h;
}

TEST(PoseHistory, InterpolatesBetweenSamples) {
  const PoseHistory h = Filled(0, 200, 10);
  for (int64_t t :
       {int64_t{15} * kMs, int64_t{3} * kMs, int64_t{199'500'000}, int64_t{120} * kMs}) {
    const auto p = h.At(t);
    ASSERT_TRUE(p.ok()) << p.status().ToString();
    EXPECT_EQ(p->t_ns, t);
    // Linear motion and constant-rate rotation are reproduced exactly by
    // lerp and slerp.
    EXPECT_LT((p->world_from_object.translation - TruePosition(t)).norm(), 1e-12);
    EXPECT_LT(AngleBetween(p->world_from_object.rotation, TrueOrientation(t)), 1e-9);
    EXPECT_TRUE(p->dof == 6);
    EXPECT_LT((p->velocity_in_world - kV).norm(), 1e-12);
  }
  // A sample's own time returns the sample.
  EXPECT_EQ(h.At(50 * kMs)->world_from_object.translation,
            Sample(50 * kMs).world_from_object.translation);
}

TEST(PoseHistory, InterpolationIsLinearBetweenNeighbours) {
  PoseHistory h;
  PoseSample a, b;
  a.t_ns = 0;
  a.world_from_object.translation = {0, 0, 0};
  b.t_ns = 20 * kMs;
  b.world_from_object.translation = {0.02, -0.04, 0.0};
  b.dof = 6;
  b.world_from_object.rotation = kQ0;
  ASSERT_TRUE(h.Push(a).ok());
  ASSERT_TRUE(h.Push(b).ok());
  const auto p = h.At(5 * kMs);
  ASSERT_TRUE(p.ok());
  EXPECT_LT((p->world_from_object.translation - Eigen::Vector3d(0.005, -0.01, 0)).norm(), 1e-15);
  // Only one neighbour has an orientation: that one is used.
  ASSERT_TRUE(p->dof == 6);
  EXPECT_LT(AngleBetween(p->world_from_object.rotation, kQ0), 1e-12);
}

TEST(PoseHistory, PredictsForwardWithinTheLimit) {
  PoseHistoryOptions options;
  options.max_extrapolation_s = 0.05;
  const PoseHistory h = Filled(0, 100, 10, options);
  for (int ahead_ms : {0, 1, 30, 50}) {
    const int64_t t = (100 + ahead_ms) * kMs;
    const auto p = h.At(t);
    ASSERT_TRUE(p.ok()) << ahead_ms << " ms: " << p.status().ToString();
    EXPECT_LT((p->world_from_object.translation - TruePosition(t)).norm(), 1e-12);
    EXPECT_LT(AngleBetween(p->world_from_object.rotation, TrueOrientation(t)), 1e-9);
  }
  const auto beyond = h.At(151 * kMs);
  ASSERT_FALSE(beyond.ok());
  EXPECT_EQ(beyond.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(beyond.status().message().find("history.max_extrapolation_s = 50.0 ms"),
            std::string::npos)
      << beyond.status().message();
}

TEST(PoseHistory, BeforeTheOldestSampleIsOutOfRange) {
  PoseHistoryOptions options;
  options.capacity = 4;
  const PoseHistory h = Filled(0, 90, 10, options);  // keeps 60, 70, 80, 90 ms
  ASSERT_EQ(h.size(), 4);
  EXPECT_EQ(h.oldest().t_ns, 60 * kMs);
  EXPECT_EQ(h.newest().t_ns, 90 * kMs);
  EXPECT_TRUE(h.At(60 * kMs).ok());
  EXPECT_TRUE(h.At(75 * kMs).ok());
  const auto old = h.At(59 * kMs);
  ASSERT_FALSE(old.ok());
  EXPECT_EQ(old.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(old.status().message().find("before the oldest"), std::string::npos);
  // Wrapped ring: interpolation still picks the right neighbours.
  EXPECT_LT((h.At(85 * kMs)->world_from_object.translation - TruePosition(85 * kMs)).norm(), 1e-12);
}

TEST(PoseHistory, DoesNotInterpolateAcrossTrackingGaps) {
  PoseHistory h;
  ASSERT_TRUE(h.Push(Sample(0)).ok());
  ASSERT_TRUE(h.Push(Sample(10 * kMs)).ok());
  ASSERT_TRUE(h.Push(Sample(1000 * kMs)).ok());  // lost for ~1 s
  EXPECT_TRUE(h.At(5 * kMs).ok());
  const auto gap = h.At(500 * kMs);
  ASSERT_FALSE(gap.ok());
  EXPECT_EQ(gap.status().code(), StatusCode::kNotFound);
  EXPECT_NE(gap.status().message().find("history.max_gap_s"), std::string::npos);
}

TEST(PoseHistory, EmptyAndOutOfOrder) {
  PoseHistory h;
  EXPECT_EQ(h.At(0).status().code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(h.Push(Sample(10 * kMs)).ok());
  EXPECT_EQ(h.Push(Sample(10 * kMs)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(h.Push(Sample(5 * kMs)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(h.size(), 1);
  h.Clear();
  EXPECT_TRUE(h.empty());
}

TEST(PoseHistoryOptions, CheckNamesTheField) {
  PoseHistoryOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.capacity = 1;
  EXPECT_NE(o.Check().message().find("history.capacity"), std::string::npos);
  o = {};
  o.max_extrapolation_s = -0.1;
  EXPECT_NE(o.Check().message().find("history.max_extrapolation_s"), std::string::npos);
  o = {};
  o.max_gap_s = 0;
  EXPECT_NE(o.Check().message().find("history.max_gap_s"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
