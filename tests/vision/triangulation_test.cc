#include "server/vision/triangulation.h"

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <cmath>
#include <cstdlib>
#include <random>

#include "server/vision/camera.h"

namespace cvbar {
namespace {

// n cameras on a 1.6 m arc in front of the canvas, all looking at its centre.
std::vector<CameraModel> ArcRig(int n) {
  std::vector<CameraModel> cams;
  for (int i = 0; i < n; ++i) {
    const double a = (n == 1 ? 0.0 : -0.5 + 1.0 * i / (n - 1));  // radians
    const Eigen::Vector3d centre(1.6 * std::sin(a), 0.1 * i, 1.6 * std::cos(a));
    cams.push_back(
        LookAtCamera("cam" + std::to_string(i), 640, 480, 600.0, centre, Eigen::Vector3d::Zero()));
  }
  return cams;
}

std::vector<Matrix34d> Projections(const std::vector<CameraModel>& cams) {
  std::vector<Matrix34d> P;
  for (const auto& c : cams) P.push_back(c.ProjectionMatrix());
  return P;
}

std::vector<Eigen::Vector2d> ProjectAll(const std::vector<CameraModel>& cams,
                                        const Eigen::Vector3d& X) {
  std::vector<Eigen::Vector2d> px;
  for (const auto& c : cams) {
    Eigen::Vector2d p;
    EXPECT_TRUE(c.Project(X, &p));
    px.push_back(p);
  }
  return px;
}

Eigen::Vector3d RandomPoint(std::mt19937& gen) {
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  return {u(gen), u(gen), u(gen)};
}

class TriangulationRigs : public ::testing::TestWithParam<int> {};

TEST_P(TriangulationRigs, RecoversExactPoints) {
  std::mt19937 gen(std::rand());
  const auto cams = ArcRig(GetParam());
  const auto P = Projections(cams);
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d X = RandomPoint(gen);
    const auto px = ProjectAll(cams, X);
    EXPECT_LT((TriangulateDlt(P, px) - X).norm(), 1e-9);
    const Triangulation t = Triangulate(P, px);
    ASSERT_TRUE(t.ok) << TriangulationFailureName(t.failure);
    EXPECT_LT((t.point_in_world - X).norm(), 1e-9);
    EXPECT_LT(t.rms_reprojection_px, 1e-6);
    EXPECT_EQ(t.views_used, GetParam());
    ASSERT_EQ(t.per_view_error_px.size(), cams.size());
  }
}

// With Gaussian pixel noise sigma, the least-squares residual over N views
// (2N measurements, 3 unknowns) has E[sum of squares] = sigma^2 (2N - 3).
TEST_P(TriangulationRigs, RefinementIsNotWorseThanDltUnderNoise) {
  const int n = GetParam();
  const double sigma = 0.1;
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0.0, sigma);
  const auto cams = ArcRig(n);
  const auto P = Projections(cams);
  const int kPoints = 5000;  // the mean has a relative sigma of 2 % (chi-square, 1 dof)
  double sse_refined = 0, sse_dlt = 0, err3d_refined = 0, err3d_dlt = 0;
  for (int k = 0; k < kPoints; ++k) {
    const Eigen::Vector3d X = RandomPoint(gen);
    auto px = ProjectAll(cams, X);
    for (auto& p : px) p += Eigen::Vector2d(noise(gen), noise(gen));
    const Eigen::Vector3d dlt = TriangulateDlt(P, px);
    const Triangulation t = Triangulate(P, px);
    ASSERT_TRUE(t.ok) << TriangulationFailureName(t.failure);
    ASSERT_EQ(t.views_used, n);
    double point_sse_dlt = 0;
    for (int i = 0; i < n; ++i) {
      Eigen::Vector2d q;
      ASSERT_TRUE(cams[i].Project(dlt, &q));
      point_sse_dlt += (q - px[i]).squaredNorm();
    }
    const double point_sse = t.rms_reprojection_px * t.rms_reprojection_px * n;
    // LM starts at the DLT point and only accepts decreasing steps.
    EXPECT_LE(point_sse, point_sse_dlt + 1e-12);
    sse_refined += point_sse;
    sse_dlt += point_sse_dlt;
    err3d_refined += (t.point_in_world - X).norm();
    err3d_dlt += (dlt - X).norm();
  }
  const double expected = sigma * sigma * (2 * n - 3);
  EXPECT_NEAR(sse_refined / kPoints, expected, 0.1 * expected);
  EXPECT_LE(sse_refined, sse_dlt);
  // Ground-truth error: no worse than DLT (2 % slack for sampling), and of
  // the order sigma * depth / focal (0.1 px at 1.6 m with f = 600: 0.27 mm).
  EXPECT_LE(err3d_refined, 1.02 * err3d_dlt);
  EXPECT_LT(err3d_refined / kPoints, 1.5e-3);
}

INSTANTIATE_TEST_SUITE_P(TwoAndFourCameras, TriangulationRigs, ::testing::Values(2, 4));

// The DLT point is the SVD solution: compare with Eigen::JacobiSVD of the
// row-normalised DLT matrix on noisy input (where the null space is not exact).
TEST(Triangulation, DltEqualsTheSvdSolution) {
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int n : {2, 3, 4}) {
    const auto cams = ArcRig(n);
    const auto P = Projections(cams);
    for (int k = 0; k < 100; ++k) {
      auto px = ProjectAll(cams, RandomPoint(gen));
      for (auto& p : px) p += Eigen::Vector2d(noise(gen), noise(gen));
      Eigen::MatrixXd A(2 * n, 4);
      for (int i = 0; i < n; ++i) {
        for (int r = 0; r < 2; ++r) {
          A.row(2 * i + r) = px[i][r] * P[i].row(2) - P[i].row(r);
          A.row(2 * i + r).normalize();
        }
      }
      const Eigen::Vector4d v =
          Eigen::JacobiSVD<Eigen::MatrixXd>(A, Eigen::ComputeFullV).matrixV().col(3);
      const Eigen::Vector3d reference = v.head<3>() / v[3];
      EXPECT_LT((TriangulateDlt(P, px) - reference).norm(), 1e-9) << n << " views";
    }
  }
}

TEST(Triangulation, RejectsAnOutlierViewWithThreeCameras) {
  std::mt19937 gen(std::rand());
  for (int n : {3, 4}) {
    const auto cams = ArcRig(n);
    const auto P = Projections(cams);
    for (int bad = 0; bad < n; ++bad) {
      const Eigen::Vector3d X = RandomPoint(gen);
      auto px = ProjectAll(cams, X);
      px[bad] += Eigen::Vector2d(15.0, -9.0);
      const Triangulation t = Triangulate(P, px);
      ASSERT_TRUE(t.ok) << n << " cameras, bad view " << bad;
      EXPECT_EQ(t.views_used, n - 1);
      EXPECT_FALSE(t.view_used[bad]);
      EXPECT_GT(t.per_view_error_px[bad], 10.0);
      EXPECT_LT((t.point_in_world - X).norm(), 1e-9);
      EXPECT_LT(t.rms_reprojection_px, 1e-6);
    }
  }
}

TEST(Triangulation, WithoutRejectionTheOutlierWouldSpoilThePoint) {
  // The same outlier in a fit that keeps every view (a huge threshold)
  // moves the point by millimetres: the rejection above is doing real work.
  const auto cams = ArcRig(3);
  const auto P = Projections(cams);
  const Eigen::Vector3d X(0.05, -0.1, 0.12);
  auto px = ProjectAll(cams, X);
  px[1] += Eigen::Vector2d(15.0, -9.0);
  TriangulationOptions keep_all;
  keep_all.max_reprojection_px = 1e6;
  const Triangulation t = Triangulate(P, px, keep_all);
  ASSERT_TRUE(t.ok);
  EXPECT_EQ(t.views_used, 3);
  EXPECT_GT((t.point_in_world - X).norm(), 1e-3);
}

TEST(Triangulation, TwoInconsistentViewsFail) {
  const auto cams = ArcRig(2);
  const auto P = Projections(cams);
  auto px = ProjectAll(cams, Eigen::Vector3d(0.0, 0.05, 0.0));
  px[0].y() += 12.0;  // off the epipolar line (cameras side by side)
  const Triangulation t = Triangulate(P, px);
  EXPECT_FALSE(t.ok);
  EXPECT_EQ(t.failure, TriangulationFailure::kReprojectionError);
  EXPECT_EQ(t.views_used, 2);
  EXPECT_GT(t.rms_reprojection_px, 2.0);
}

TEST(Triangulation, RejectsPointsBehindTheCameras) {
  const auto cams = ArcRig(2);
  const auto P = Projections(cams);
  // Behind both cameras (they sit at z ~ 1.5 and look towards -z): its
  // "pixels" are where the ray through the point, continued backwards, lands.
  const Eigen::Vector3d X(0.1, 0.2, 4.0);
  std::vector<Eigen::Vector2d> px;
  for (const auto& Pi : P) {
    const Eigen::Vector3d p = Pi.leftCols<3>() * X + Pi.col(3);
    ASSERT_LT(p.z(), 0);
    px.emplace_back(p.x() / p.z(), p.y() / p.z());
  }
  const Triangulation t = Triangulate(P, px);
  EXPECT_FALSE(t.ok);
  EXPECT_EQ(t.failure, TriangulationFailure::kBehindCamera);
}

TEST(Triangulation, OneViewIsTooFew) {
  const auto cams = ArcRig(1);
  const Triangulation t = Triangulate(Projections(cams), ProjectAll(cams, Eigen::Vector3d::Zero()));
  EXPECT_FALSE(t.ok);
  EXPECT_EQ(t.failure, TriangulationFailure::kTooFewViews);
}

TEST(Triangulation, NoIterationsReturnsTheDltPoint) {
  std::mt19937 gen(std::rand());
  std::normal_distribution<double> noise(0.0, 0.5);
  const auto cams = ArcRig(3);
  const auto P = Projections(cams);
  auto px = ProjectAll(cams, RandomPoint(gen));
  for (auto& p : px) p += Eigen::Vector2d(noise(gen), noise(gen));
  TriangulationOptions options;
  options.max_iterations = 0;
  options.max_reprojection_px = 10;
  const Triangulation t = Triangulate(P, px, options);
  ASSERT_TRUE(t.ok);
  EXPECT_LT((t.point_in_world - TriangulateDlt(P, px)).norm(), 1e-12);
}

TEST(TriangulationOptions, CheckNamesTheField) {
  TriangulationOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.max_reprojection_px = 0;
  EXPECT_NE(o.Check().message().find("triangulation.max_reprojection_px"), std::string::npos);
  o = {};
  o.min_depth_m = -1;
  EXPECT_NE(o.Check().message().find("triangulation.min_depth_m"), std::string::npos);
  o = {};
  o.max_iterations = -1;
  EXPECT_NE(o.Check().message().find("triangulation.max_iterations"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
