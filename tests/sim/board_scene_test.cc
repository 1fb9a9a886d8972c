// The "board" scenario: the synthetic rig renders a waved chessboard that
// OpenCV's detector finds where the ground truth projects its corners, in
// every camera; the board holds still between moves, cycles, hides what is
// behind it, and the scenario fails cleanly on a rig it cannot serve.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "server/sim/synthetic_rig.h"

namespace cvbar {
namespace {

constexpr double kMove = 0.6, kHold = 0.8, kCycle = kMove + kHold;

// The board's inner corners as camera `camera` sees them at t_s (ideal
// pinhole: the rig has no distortion).
std::vector<Eigen::Vector2d> TrueCorners(const SyntheticRig& rig, int camera, double t_s) {
  const GroundTruth truth = rig.Truth(t_s);
  const PropTruth* board = truth.FindProp("board");
  EXPECT_NE(board, nullptr);
  std::vector<Eigen::Vector2d> out;
  if (!board) return out;
  for (const Eigen::Vector3d& c : BoardSpec{}.Corners()) {
    Eigen::Vector2d px;
    EXPECT_TRUE(
        rig.rig().cameras[static_cast<size_t>(camera)].Project(board->world_from_prop * c, &px));
    out.push_back(px);
  }
  return out;
}

// RMS (px) between the detected corners and the truth (in either order: a
// chessboard looks the same turned by 180 degrees), -1 when none is found.
double DetectionRms(const cv::Mat& bgr, const std::vector<Eigen::Vector2d>& truth) {
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::Point2f> found;
  if (!cv::findChessboardCornersSB(grey, cv::Size(9, 6), found)) return -1;
  cv::cornerSubPix(grey, found, cv::Size(4, 4), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
  double sum = 0, sum_reversed = 0;
  const size_t n = found.size();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d p(found[k].x, found[k].y);
    sum += (p - truth[k]).squaredNorm();
    sum_reversed += (p - truth[n - 1 - k]).squaredNorm();
  }
  return std::sqrt(std::min(sum, sum_reversed) / static_cast<double>(n));
}

SyntheticRig BoardRig() {
  const SyntheticRigOptions o;
  Result<SyntheticScene> scene = SceneByName("board", MakeSyntheticCameras(o));
  EXPECT_TRUE(scene.ok()) << scene.status().message();
  return SyntheticRig(o, *scene);
}

TEST(BoardScene, DetectedCornersMatchTheTruthInEveryCamera) {
  const SyntheticRig rig = BoardRig();
  double worst = 0;
  for (int hold = 0; hold < 8; ++hold) {
    const double t = hold * kCycle + kMove + 0.4;
    const std::vector<cv::Mat> views = rig.Render(t, static_cast<uint64_t>(hold));
    for (int c = 0; c < rig.camera_count(); ++c) {
      const double rms = DetectionRms(views[static_cast<size_t>(c)], TrueCorners(rig, c, t));
      EXPECT_GE(rms, 0) << "hold " << hold << " camera " << c << ": no board found";
      EXPECT_LT(rms, 0.15) << "hold " << hold << " camera " << c;
      worst = std::max(worst, rms);
    }
  }
  std::printf("worst corner RMS over 8 holds x 2 cameras: %.3f px\n", worst);
}

TEST(BoardScene, HoldsStillBetweenMovesAndCycles) {
  const SyntheticRig rig = BoardRig();
  auto pose = [&rig](double t) { return rig.Truth(t).FindProp("board")->world_from_prop; };
  auto moved = [](const Rigid3d& a, const Rigid3d& b) {
    return (a.translation - b.translation).norm() + a.rotation.angularDistance(b.rotation);
  };
  std::vector<Rigid3d> held;
  for (int k = 0; k < 24; ++k) {
    const double begin = k * kCycle + kMove;
    const Rigid3d p = pose(begin + 0.01);
    EXPECT_LT(moved(p, pose(begin + kHold - 0.01)), 1e-12) << "hold " << k;
    EXPECT_GT(moved(p, pose(begin - kMove / 2)), 1e-3) << "move into hold " << k;
    for (const Rigid3d& h : held) EXPECT_GT(moved(p, h), 0.02) << "hold " << k << " repeats";
    held.push_back(p);
  }
  // The cycle: 24 poses, then the first again.
  EXPECT_LT(moved(pose(kMove + 0.3), pose(24 * kCycle + kMove + 0.3)), 1e-9);
  // Scene time only: a render is a function of (t, frame index).
  const cv::Mat a = rig.RenderCamera(0, 3.3, 7), b = rig.RenderCamera(0, 3.3, 7);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

TEST(BoardScene, BoardHidesWhatIsBehindIt) {
  const SyntheticRigOptions o;
  const Rig cams = MakeSyntheticCameras(o);
  Result<SyntheticScene> scene = BoardScene(cams, BoardSpec{}, 1);
  ASSERT_TRUE(scene.ok()) << scene.status().message();
  const Rigid3d world_from_board = scene->props[0].world_from_prop(1.0);
  const Eigen::Vector3d centre_in_board(0.1, 0.0625, 0.0);
  // A ball 5 cm behind the board's centre (the printed side faces -z, the
  // cameras), and one far to the side, in nobody's way.
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = StaticTrajectory(
      Rigid3d::Translation(world_from_board * (centre_in_board + Eigen::Vector3d(0, 0, 0.05))));
  ball.markers = {{"ball.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  scene->props.push_back(ball);
  const SyntheticRig rig(o, *scene);
  const GroundTruth truth = rig.Truth(1.0);
  const MarkerTruth* red = truth.FindMarker("ball.red");
  ASSERT_NE(red, nullptr);
  for (int c = 0; c < rig.camera_count(); ++c) {
    EXPECT_TRUE(red->views[static_cast<size_t>(c)].in_image) << c;
    EXPECT_FALSE(red->views[static_cast<size_t>(c)].visible) << c;
    // No red where the ball would be.
    const cv::Mat img = rig.RenderCamera(c, 1.0, 1);
    const Eigen::Vector2d px = red->views[static_cast<size_t>(c)].pixel;
    const cv::Vec3b p = img.at<cv::Vec3b>(static_cast<int>(px.y()), static_cast<int>(px.x()));
    EXPECT_LT(p[2] - (p[0] + p[1]) / 2, 20) << "camera " << c << " shows the ball";
  }
}

TEST(BoardScene, FailsOnARigItCannotServe) {
  const Result<SyntheticScene> none = BoardScene(Rig{});
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(none.status().message().find("scenario board"), std::string::npos);
  BoardSpec huge;
  huge.square_m = 0.5;
  const Result<SyntheticScene> big = BoardScene(MakeSyntheticCameras({}), huge);
  ASSERT_FALSE(big.ok());
  EXPECT_NE(big.status().message().find("scenario board"), std::string::npos)
      << big.status().message();
  EXPECT_FALSE(BoardScene(MakeSyntheticCameras({}), BoardSpec{}, 24, 0.0).ok());
}

}  // namespace
}  // namespace cvbar
