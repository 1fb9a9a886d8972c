#include "server/vision/rigid_body.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdlib>
#include <numeric>
#include <random>

namespace cvbar {
namespace {

// A head target: four markers, not coplanar, 6-12 cm apart.
RigidBodyModel Head(std::vector<int> colours = {0, 1, 2, 3}) {
  RigidBodyModel m;
  m.name = "head";
  const std::vector<Eigen::Vector3d> p = {
      {0, 0, 0}, {0.09, 0, 0.01}, {0.02, 0.07, 0}, {0.05, 0.03, 0.05}};
  for (size_t i = 0; i < p.size(); ++i) m.markers.push_back({colours[i], p[i]});
  return m;
}

Rigid3d RandomPose(std::mt19937& gen) {
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Quaterniond q(Eigen::Vector4d(u(gen), u(gen), u(gen), u(gen)).normalized());
  return Rigid3d(q, Eigen::Vector3d(0.3 * u(gen), 0.3 * u(gen), 0.3 * u(gen) + 0.4));
}

std::vector<MarkerCandidate> Observe(const RigidBodyModel& model, const Rigid3d& T) {
  std::vector<MarkerCandidate> c;
  for (const auto& m : model.markers) c.push_back({m.colour, T * m.position_in_body});
  return c;
}

RigidBodyFitter MakeFitter(RigidBodyModel model, RigidBodyOptions options = {}) {
  auto f = RigidBodyFitter::Create(std::move(model), options);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return std::move(f).value();
}

double RotationError(const Rigid3d& a, const Rigid3d& b) {
  return a.rotation.angularDistance(b.rotation);
}

TEST(RigidBody, RecoversAnExactPose) {
  std::mt19937 gen(std::rand());
  const RigidBodyFitter fitter = MakeFitter(Head());
  for (int trial = 0; trial < 100; ++trial) {
    const Rigid3d T = RandomPose(gen);
    auto c = Observe(Head(), T);
    c.push_back({7, {0.1, 0.2, 0.3}});  // another object's marker
    std::vector<int> perm(c.size());
    std::iota(perm.begin(), perm.end(), 0);
    std::shuffle(perm.begin(), perm.end(), gen);
    std::vector<MarkerCandidate> shuffled;
    for (int p : perm) shuffled.push_back(c[p]);
    const auto fit = fitter.Fit(shuffled);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    EXPECT_EQ(fit->markers_used, 4);
    EXPECT_LT(fit->rms_m, 1e-12);
    EXPECT_LT((fit->world_from_body.translation - T.translation).norm(), 1e-12);
    EXPECT_LT(RotationError(fit->world_from_body, T), 1e-9);
    EXPECT_FALSE(fit->ambiguous);
    for (int m = 0; m < 4; ++m) EXPECT_EQ(perm[fit->candidate_of_marker[m]], m);
  }
}

// With isotropic noise sigma per coordinate, n markers and 6 pose
// parameters, E[sum of squared residuals] = sigma^2 (3n - 6).
TEST(RigidBody, NoisyFitHasTheExpectedResidual) {
  std::mt19937 gen(std::rand());
  const double sigma = 0.001;
  std::normal_distribution<double> noise(0, sigma);
  const RigidBodyFitter fitter = MakeFitter(Head());
  const int kTrials = 1000;
  double mean_sq = 0, mean_pos = 0, mean_rot = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const Rigid3d T = RandomPose(gen);
    auto c = Observe(Head(), T);
    for (auto& m : c) m.point_in_world += Eigen::Vector3d(noise(gen), noise(gen), noise(gen));
    const auto fit = fitter.Fit(c);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    ASSERT_EQ(fit->markers_used, 4);
    mean_sq += fit->rms_m * fit->rms_m / kTrials;
    mean_pos += (fit->world_from_body.translation - T.translation).norm() / kTrials;
    mean_rot += RotationError(fit->world_from_body, T) / kTrials;
  }
  const double expected = sigma * sigma * (3 * 4 - 6) / 4;
  EXPECT_NEAR(mean_sq, expected, 0.1 * expected);
  EXPECT_LT(mean_pos, 3 * sigma);
  EXPECT_LT(mean_rot, 0.05);  // rad; 1 mm on a 5-9 cm lever arm
}

TEST(RigidBody, KabschAgreesWithEigenUmeyama) {
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0, 0.002);
  const RigidBodyModel head = Head();
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Eigen::Vector3d> body, world;
    const Rigid3d T = RandomPose(gen);
    Eigen::Matrix<double, 3, Eigen::Dynamic> src(3, 4), dst(3, 4);
    for (int i = 0; i < 4; ++i) {
      body.push_back(head.markers[i].position_in_body);
      world.push_back(T * body.back() + Eigen::Vector3d(noise(gen), noise(gen), noise(gen)));
      src.col(i) = body.back();
      dst.col(i) = world.back();
    }
    const Eigen::Matrix4d reference = Eigen::umeyama(src, dst, false);
    const Rigid3d fit = KabschFit(body, world);
    EXPECT_LT((fit.RotationMatrix() - reference.topLeftCorner<3, 3>()).norm(), 1e-9);
    EXPECT_LT((fit.translation - reference.topRightCorner<3, 1>()).norm(), 1e-9);
  }
}

TEST(RigidBody, ToleratesOneMissingMarker) {
  std::mt19937 gen(std::rand());
  const RigidBodyFitter fitter = MakeFitter(Head());
  for (int missing = 0; missing < 4; ++missing) {
    const Rigid3d T = RandomPose(gen);
    auto c = Observe(Head(), T);
    c.erase(c.begin() + missing);
    const auto fit = fitter.Fit(c);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    EXPECT_EQ(fit->markers_used, 3);
    EXPECT_EQ(fit->candidate_of_marker[missing], -1);
    EXPECT_LT((fit->world_from_body.translation - T.translation).norm(), 1e-12);
    EXPECT_LT(RotationError(fit->world_from_body, T), 1e-9);
  }
  // Two missing leaves two: not a pose.
  auto c = Observe(Head(), RandomPose(gen));
  c.resize(2);
  const auto fit = fitter.Fit(c);
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(fit.status().code(), StatusCode::kNotFound);
  EXPECT_NE(fit.status().message().find("rigid body 'head'"), std::string::npos);
  EXPECT_NE(fit.status().message().find("need 3"), std::string::npos);
}

TEST(RigidBody, SharedColoursAreResolvedByDistances) {
  std::mt19937 gen(std::rand());
  for (const std::vector<int>& colours :
       {std::vector<int>{0, 0, 1, 1}, std::vector<int>{5, 5, 5, 5}}) {
    const RigidBodyFitter fitter = MakeFitter(Head(colours));
    for (int trial = 0; trial < 20; ++trial) {
      const Rigid3d T = RandomPose(gen);
      auto c = Observe(Head(colours), T);
      std::vector<int> perm = {0, 1, 2, 3};
      std::shuffle(perm.begin(), perm.end(), gen);
      std::vector<MarkerCandidate> shuffled;
      for (int p : perm) shuffled.push_back(c[p]);
      const auto fit = fitter.Fit(shuffled);
      ASSERT_TRUE(fit.ok()) << fit.status().ToString();
      EXPECT_EQ(fit->markers_used, 4);
      EXPECT_FALSE(fit->ambiguous);
      EXPECT_LT(RotationError(fit->world_from_body, T), 1e-9);
      for (int m = 0; m < 4; ++m) EXPECT_EQ(perm[fit->candidate_of_marker[m]], m);
    }
  }
}

TEST(RigidBody, WrongAssignmentIsRejectedByTheDistanceCheck) {
  std::mt19937 gen(std::rand());
  const std::vector<int> colours = {0, 0, 1, 2};
  const Rigid3d T = RandomPose(gen);
  auto c = Observe(Head(colours), T);
  // A ghost of colour 0 (e.g. a wrong stereo pair) 4 cm from marker 1 along
  // the body's z axis: taking it for either colour-0 marker breaks the
  // distance signature by more than the 8 mm tolerance (by 12-14 mm).
  const Eigen::Vector3d ghost =
      T * (Head().markers[1].position_in_body + Eigen::Vector3d(0, 0, 0.04));
  c.push_back({0, ghost});
  // With the distance check, the true markers win.
  const RigidBodyFitter fitter = MakeFitter(Head(colours));
  auto fit = fitter.Fit(c);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_EQ(fit->candidate_of_marker, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_LT(fit->rms_m, 1e-12);
  // Without the true marker 1 the ghost is not taken in its place: the fit
  // uses the three remaining markers.
  c.erase(c.begin() + 1);
  fit = fitter.Fit(c);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_EQ(fit->markers_used, 3);
  EXPECT_EQ(fit->candidate_of_marker, (std::vector<int>{0, -1, 1, 2}));
  EXPECT_LT(RotationError(fit->world_from_body, T), 1e-9);
  // A tolerance wide enough to admit the ghost lets it spoil the fit, which
  // the RMS gate then rejects: the distance check is what kept it out.
  RigidBodyOptions loose;
  loose.distance_tolerance_m = 0.05;
  loose.max_missing = 0;
  const auto spoiled = MakeFitter(Head(colours), loose).Fit(c);
  ASSERT_FALSE(spoiled.ok());
  EXPECT_EQ(spoiled.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(spoiled.status().message().find("rigid_body.max_rms_m"), std::string::npos);
}

TEST(RigidBody, SymmetricBodyIsFlaggedAmbiguous) {
  RigidBodyModel square;
  square.name = "square";
  for (const auto& p : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.1, 0, 0),
                        Eigen::Vector3d(0.1, 0.1, 0), Eigen::Vector3d(0, 0.1, 0)}) {
    square.markers.push_back({0, p});
  }
  std::mt19937 gen(std::rand());
  const auto fit = MakeFitter(square).Fit(Observe(square, RandomPose(gen)));
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_TRUE(fit->ambiguous);
  EXPECT_LT(fit->rms_m, 1e-12);
}

TEST(RigidBody, CollinearMarkersAreRejected) {
  RigidBodyModel stick;
  stick.name = "stick";
  for (double x : {0.0, 0.05, 0.12}) stick.markers.push_back({0, {x, 0.001 * x, 0}});
  auto created = RigidBodyFitter::Create(stick);
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(created.status().message().find("rigid body 'stick'"), std::string::npos);
  EXPECT_NE(created.status().message().find("collinear"), std::string::npos);

  // Three collinear markers and one off the line: with the off-line one
  // hidden the rest cannot give an orientation.
  RigidBodyModel wand = stick;
  wand.name = "wand";
  for (int i = 0; i < 3; ++i) wand.markers[i].colour = i;
  wand.markers.push_back({3, {0.05, 0.06, 0}});
  const RigidBodyFitter fitter = MakeFitter(wand);
  std::mt19937 gen(std::rand());
  auto c = Observe(wand, RandomPose(gen));
  ASSERT_TRUE(fitter.Fit(c).ok());
  c.pop_back();
  const auto fit = fitter.Fit(c);
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(fit.status().message().find("collinear"), std::string::npos);
}

TEST(RigidBody, CreateRejectsBadModels) {
  RigidBodyModel two = Head();
  two.markers.resize(2);
  EXPECT_NE(RigidBodyFitter::Create(two).status().message().find("markers: need 3"),
            std::string::npos);
  RigidBodyModel neg = Head();
  neg.markers[2].colour = -1;
  EXPECT_NE(RigidBodyFitter::Create(neg).status().message().find("markers[2].colour"),
            std::string::npos);
  RigidBodyModel twin = Head();
  twin.markers[3].position_in_body = twin.markers[1].position_in_body;
  EXPECT_NE(RigidBodyFitter::Create(twin).status().message().find("closer than"),
            std::string::npos);
  RigidBodyOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.max_rms_m = 0;
  EXPECT_NE(o.Check().message().find("rigid_body.max_rms_m"), std::string::npos);
  o = {};
  o.distance_tolerance_m = 0;
  EXPECT_NE(o.Check().message().find("rigid_body.distance_tolerance_m"), std::string::npos);
  o = {};
  o.max_missing = -1;
  EXPECT_NE(o.Check().message().find("rigid_body.max_missing"), std::string::npos);
  o = {};
  o.min_off_axis_m = 0;
  EXPECT_NE(o.Check().message().find("rigid_body.min_off_axis_m"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
