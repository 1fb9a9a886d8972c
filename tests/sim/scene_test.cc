#include "server/sim/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace cvbar {
namespace {

constexpr double kPi = std::numbers::pi;

TEST(Scene, PosesAtEvaluatesEveryPropInOrder) {
  SyntheticScene s;
  SyntheticProp a, b;
  a.name = "a";
  a.world_from_prop = StaticTrajectory(Rigid3d::Translation({1, 2, 3}));
  b.name = "b";
  b.world_from_prop = [](double t) { return Rigid3d::Translation({t, 0, 0}); };
  s.props = {a, b};
  const std::vector<Rigid3d> poses = s.PosesAt(0.25);
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_EQ(poses[0].translation, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(poses[1].translation, Eigen::Vector3d(0.25, 0, 0));
  EXPECT_TRUE(SyntheticScene{}.PosesAt(1.0).empty());
}

TEST(Scene, IlluminationAtTakesTheLatestChangeBegun) {
  SyntheticScene s;
  EXPECT_EQ(s.IlluminationAt(5.0).gain, 1.0);  // nothing listed: full light, no cast
  s.illumination = {{2.0, 0.5, {1, 1, 1}}, {1.0, 0.8, {1, 1, 1}}, {2.0, 0.6, {0.9, 1, 1}}};
  EXPECT_EQ(s.IlluminationAt(0.5).gain, 1.0);  // before the first change
  EXPECT_EQ(s.IlluminationAt(1.0).gain, 0.8);
  EXPECT_EQ(s.IlluminationAt(1.9).gain, 0.8);
  // Two changes at 2.0: the one listed last applies.
  EXPECT_EQ(s.IlluminationAt(2.0).gain, 0.6);
  EXPECT_EQ(s.IlluminationAt(9.0).channel_gain_bgr[0], 0.9);
}

TEST(Scene, LissajousTrajectoryMovesAndTurnsAsSpecified) {
  LissajousMotion m;
  m.centre_in_world = {0.1, 0.2, 1.5};
  m.amplitude_m = {0.3, 0, 0};
  m.frequency_hz = {0.25, 0, 0};
  m.angle_amplitude_rad = {0.4, 0, 0};  // yaw only
  m.angle_frequency_hz = {0.25, 0, 0};
  const Trajectory traj = LissajousTrajectory(m);
  // A quarter period: the sines are at their peak.
  const Rigid3d p = traj(1.0);
  EXPECT_NEAR((p.translation - Eigen::Vector3d(0.4, 0.2, 1.5)).norm(), 0, 1e-12);
  EXPECT_NEAR(p.rotation.norm(), 1.0, 1e-12);
  // Yaw turns about world y: +x goes to (cos, 0, -sin).
  const Eigen::Vector3d x = p.rotation * Eigen::Vector3d::UnitX();
  EXPECT_NEAR((x - Eigen::Vector3d(std::cos(0.4), 0, -std::sin(0.4))).norm(), 0, 1e-12);
  EXPECT_NEAR(traj(0.0).rotation.angularDistance(Eigen::Quaterniond::Identity()), 0, 1e-12);
  // base_rotation is applied first.
  m.base_rotation = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d y = LissajousTrajectory(m)(0.0).rotation * Eigen::Vector3d::UnitX();
  EXPECT_NEAR((y - Eigen::Vector3d::UnitY()).norm(), 0, 1e-12);
}

TEST(Scene, FreezeAfterHoldsThePoseOfTheStopTime) {
  const Trajectory moving = [](double t) { return Rigid3d::Translation({t, 0, 0}); };
  const Trajectory frozen = FreezeAfter(moving, 2.0);
  EXPECT_EQ(frozen(1.5).translation.x(), 1.5);
  EXPECT_EQ(frozen(2.0).translation.x(), 2.0);
  EXPECT_EQ(frozen(7.0).translation.x(), 2.0);
}

TEST(Scene, LinearTrajectoryMovesAtConstantVelocityAndKeepsItsOrientation) {
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
  const Trajectory line = LinearTrajectory(Rigid3d(q, {0.1, 0, 1.5}), {0.5, 0, -0.2});
  EXPECT_NEAR((line(2.0).translation - Eigen::Vector3d(1.1, 0, 1.1)).norm(), 0, 1e-12);
  EXPECT_NEAR((line(-1.0).translation - Eigen::Vector3d(-0.4, 0, 1.7)).norm(), 0, 1e-12);
  EXPECT_NEAR(line(7.0).rotation.angularDistance(q), 0, 1e-12);
}

TEST(Scene, TurningTrajectoryTurnsAtItsRateAboutItsAxisThroughTheOrigin) {
  const Eigen::Quaterniond q0(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()));
  const Trajectory turn =
      TurningTrajectory(Rigid3d(q0, {0, 0, 1.5}), {0, 2, 0}, /*rate_rad_s=*/kPi / 2);
  const Rigid3d p = turn(1.0);  // a quarter turn about world y
  EXPECT_EQ(p.translation, Eigen::Vector3d(0, 0, 1.5));
  const Eigen::Quaterniond expected =
      Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY())) * q0;
  EXPECT_NEAR(p.rotation.angularDistance(expected), 0, 1e-12);
  EXPECT_NEAR(turn(0.5).rotation.angularDistance(turn(0.25).rotation), kPi / 8, 1e-12);
}

TEST(Scene, RepeatedPassesStartOverAfterEachGapAndParkBetween) {
  const Trajectory pass = [](double t) { return Rigid3d::Translation({t, 0, 0}); };
  const Rigid3d parked = Rigid3d::Translation({9, 9, 9});
  const Trajectory passes = RepeatedPasses(pass, /*pass_s=*/2.0, /*gap_s=*/1.0, parked);
  EXPECT_EQ(passes(0.5).translation.x(), 0.5);
  EXPECT_EQ(passes(2.5).translation, parked.translation);
  EXPECT_EQ(passes(3.0).translation.x(), 0.0);  // the second pass begins
  EXPECT_NEAR(passes(4.75).translation.x(), 1.75, 1e-12);
  EXPECT_EQ(passes(5.0).translation, parked.translation);
}

TEST(Scene, ReverseAfterRetracesThePathAtTheSameSpeed) {
  const Trajectory moving = [](double t) { return Rigid3d::Translation({2 * t, 0, 0}); };
  const Trajectory back = ReverseAfter(moving, 1.0);
  EXPECT_EQ(back(0.5).translation.x(), 1.0);
  EXPECT_EQ(back(1.0).translation.x(), 2.0);
  EXPECT_EQ(back(1.5).translation.x(), 1.0);
  EXPECT_EQ(back(3.0).translation.x(), -2.0);
}

TEST(Scene, CheckNamesTheBadField) {
  SyntheticScene s;
  SyntheticProp p;
  p.name = "p";
  s.props = {p};
  EXPECT_EQ(s.Check(2).message(), "scene.props[0].world_from_prop: missing");
  s.props[0].world_from_prop = StaticTrajectory(Rigid3d());
  EXPECT_TRUE(s.Check(2).ok());
  s.illumination = {{0.0, 0.0, {1, 1, 1}}};
  EXPECT_EQ(s.Check(2).message(), "scene.illumination[0].gain: must be > 0");
}

}  // namespace
}  // namespace cvbar
