// Synthetic chessboard views: OpenCV's own detector finds the corners where
// the renderer says they are, with and without noise; partial views say
// which corners left the image; renders are deterministic.
#include "server/sim/board.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/vision/test_camera.h"

namespace cvbar {
namespace {

using testing_util::TestCamera;

// RMS distance (px) between detected corners and the truth, or -1 when the
// board is not found.
double DetectionRms(const BoardView& view, const BoardSpec& board) {
  std::vector<cv::Point2f> found;
  if (!cv::findChessboardCornersSB(view.image, cv::Size(board.cols, board.rows), found,
                                   cv::CALIB_CB_ACCURACY))
    return -1;
  // SB alone is within ~0.25 px on these views; cornerSubPix on the
  // saddle brings it to the renderer's truth (what the calib detector does).
  cv::Mat grey = view.image;
  if (grey.channels() == 3) cv::cvtColor(grey, grey, cv::COLOR_BGR2GRAY);
  cv::cornerSubPix(grey, found, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
  // A chessboard looks the same turned by 180 degrees: the detector may
  // start from either end, so the truth is compared in both orders.
  double sum = 0, sum_reversed = 0;
  const size_t n = found.size();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d p(found[k].x, found[k].y);
    sum += (p - view.corners[k]).squaredNorm();
    sum_reversed += (p - view.corners[n - 1 - k]).squaredNorm();
  }
  return std::sqrt(std::min(sum, sum_reversed) / n);
}

TEST(Board, DetectedCornersMatchTheTruthWithoutNoise) {
  BoardSpec board;
  board.square_m = 0.04;  // squares of 10+ px at 1.5 m: the detector's accuracy holds
  BoardRenderOptions o;
  o.noise_sigma = 0;
  const BoardRenderer r(TestCamera(), board, o);
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(r.camera(), board, 6, 11);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  for (size_t v = 0; v < poses->size(); ++v) {
    const BoardView view = r.Render((*poses)[v], v);
    ASSERT_TRUE(view.AllCornersInImage());
    const double rms = DetectionRms(view, board);
    EXPECT_GE(rms, 0) << "view " << v << ": no board found";
    EXPECT_LT(rms, 0.1) << "view " << v;
    std::printf("view %zu: %.3f px RMS\n", v, rms);
  }
}

TEST(Board, DetectedCornersMatchTheTruthWithNoise) {
  BoardSpec board;
  board.square_m = 0.04;  // squares of 10+ px at 1.5 m: the detector's accuracy holds
  BoardRenderOptions o;
  o.noise_sigma = 2;
  o.colour = true;
  const BoardRenderer r(TestCamera(), board, o);
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(r.camera(), board, 6, 12);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  for (size_t v = 0; v < poses->size(); ++v) {
    const BoardView view = r.Render((*poses)[v], 100 + v);
    EXPECT_EQ(view.image.type(), CV_8UC3);
    const double rms = DetectionRms(view, board);
    EXPECT_GE(rms, 0) << "view " << v << ": no board found";
    EXPECT_LT(rms, 0.2) << "view " << v;
    std::printf("view %zu: %.3f px RMS\n", v, rms);
  }
}

TEST(Board, PosesKeepTheBoardInViewAtTheAskedDistanceAndTilt) {
  BoardSpec board;
  board.square_m = 0.04;  // squares of 10+ px at 1.5 m: the detector's accuracy holds
  const CameraModel cam = TestCamera();
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(cam, board, 20, 3);
  ASSERT_TRUE(poses.ok());
  ASSERT_EQ(poses->size(), 20u);
  const BoardRenderer r(cam, board, BoardRenderOptions{1, 0, 0});
  for (const Rigid3d& p : *poses) {
    const Eigen::Vector3d centre = p * Eigen::Vector3d(4 * 0.04, 2.5 * 0.04, 0);
    EXPECT_GE(centre.norm(), 0.5 - 1e-9);
    EXPECT_LE(centre.norm(), 1.5 + 1e-9);
    const double tilt = std::acos((p.rotation * Eigen::Vector3d::UnitZ()).z()) * 180 / M_PI;
    EXPECT_LE(tilt, 40.0 + 1e-6);
    std::vector<bool> in;
    r.ProjectCorners(p, &in);
    for (bool b : in) EXPECT_TRUE(b);
  }
  // Deterministic in the seed.
  Result<std::vector<Rigid3d>> again = VariedBoardPoses(cam, board, 20, 3);
  EXPECT_EQ((*again)[7].translation, (*poses)[7].translation);
}

TEST(Board, PartlyOutOfViewReportsTheCornersOutside) {
  BoardSpec board;
  board.square_m = 0.04;  // squares of 10+ px at 1.5 m: the detector's accuracy holds
  const BoardRenderer r(TestCamera(), board, BoardRenderOptions{2, 0.7, 0});
  // Board facing the camera at 0.6 m, its first column left of the image.
  const Rigid3d camera_from_board = Rigid3d::Translation(Eigen::Vector3d(-0.5, -0.1, 0.8));
  const BoardView view = r.Render(camera_from_board, 1);
  EXPECT_FALSE(view.AllCornersInImage());
  int outside = 0;
  for (size_t k = 0; k < view.corners.size(); ++k) {
    const bool inside = view.corners[k].x() >= 0 && view.corners[k].x() <= 639;
    EXPECT_EQ(view.corner_in_image[k], inside) << k;
    outside += !view.corner_in_image[k];
  }
  EXPECT_GT(outside, 0);
  EXPECT_LT(outside, 54);
  std::vector<cv::Point2f> found;
  EXPECT_FALSE(cv::findChessboardCornersSB(view.image, cv::Size(9, 6), found));
}

TEST(Board, RenderIsDeterministicInTheSeed) {
  BoardSpec board;
  board.square_m = 0.04;  // squares of 10+ px at 1.5 m: the detector's accuracy holds
  const BoardRenderer r(TestCamera(), board, BoardRenderOptions{2, 0.7, 2});
  const Rigid3d pose = Rigid3d::Translation(Eigen::Vector3d(-0.16, -0.1, 0.8));
  const cv::Mat a = r.Render(pose, 5).image, b = r.Render(pose, 5).image,
                c = r.Render(pose, 6).image;
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_INF), 0);
}

TEST(Board, ACharucoBoardsCornersSitOneSquareIn) {
  BoardSpec b;
  b.kind = BoardKind::kCharuco;
  b.cols = 5;
  b.rows = 4;
  b.square_m = 0.05;
  b.marker_m = 0.03;
  ASSERT_TRUE(b.Check().ok()) << b.Check().message();
  EXPECT_EQ(b.Text(), "charuco:5x4");
  EXPECT_EQ(b.CornerCount(), 12);
  const std::vector<Eigen::Vector3d> c = b.Corners();
  ASSERT_EQ(c.size(), 12u);
  EXPECT_EQ(c[0], Eigen::Vector3d(0.05, 0.05, 0));
  EXPECT_EQ(c[5], Eigen::Vector3d(2 * 0.05, 2 * 0.05, 0));  // id 5 = 1 * 4 + 1: (i, j) = (1, 1)
}

TEST(Board, ChecksNameTheField) {
  BoardSpec b;
  b.cols = 1;
  EXPECT_EQ(b.Check().message(), "--board: inner corners must be in [2, 100] each");
  b = BoardSpec{};
  b.margin_squares = -1;
  EXPECT_EQ(b.Check().message(), "margin_squares: must be in [0, 10]");
  BoardRenderOptions o;
  o.supersample = 0;
  EXPECT_NE(o.Check().message().find("supersample"), std::string::npos);
}

}  // namespace
}  // namespace cvbar

namespace cvbar {
namespace {

// The chessboard of `board` as a picture, `texels` per square, its margin
// white: what a user would print.
TexturedBoard ChessboardTexture(const BoardSpec& board, int texels) {
  const int margin = static_cast<int>(board.margin_squares * texels);
  const int w = (board.cols + 1) * texels + 2 * margin, h = (board.rows + 1) * texels + 2 * margin;
  TexturedBoard t;
  t.texture = cv::Mat(h, w, CV_8UC1, cv::Scalar(255));
  for (int r = 0; r <= board.rows; ++r)
    for (int c = 0; c <= board.cols; ++c)
      if ((r + c) % 2 == 0)
        t.texture(cv::Rect(margin + c * texels, margin + r * texels, texels, texels)) = 0;
  t.metres_per_texel = board.square_m / texels;
  t.origin_texel = Eigen::Vector2d(margin + texels, margin + texels);  // inner corner (0, 0)
  t.corners = board.Corners();
  return t;
}

TEST(Board, ATexturedBoardRendersLikeTheChessboardAndItsCornersAreExact) {
  BoardSpec board;
  board.square_m = 0.04;
  BoardRenderOptions o;
  o.noise_sigma = 0;
  const BoardRenderer chess(TestCamera(), board, o);
  const BoardRenderer textured(TestCamera(), ChessboardTexture(board, 64), o);
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(chess.camera(), board, 4, 21);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  for (size_t v = 0; v < poses->size(); ++v) {
    const BoardView a = chess.Render((*poses)[v], v), b = textured.Render((*poses)[v], v);
    // Same picture, same geometry: the images agree to rounding at edges.
    cv::Mat diff;
    cv::absdiff(a.image, b.image, diff);
    EXPECT_LT(cv::mean(diff)[0], 0.05) << "view " << v;
    ASSERT_EQ(b.corners.size(), a.corners.size());
    for (size_t k = 0; k < a.corners.size(); ++k)
      EXPECT_LT((a.corners[k] - b.corners[k]).norm(), 1e-9);
    const double rms = DetectionRms(b, board);
    ASSERT_GE(rms, 0) << "view " << v << ": no board found";
    EXPECT_LT(rms, 0.1) << "view " << v;
  }
}

TEST(Board, TexturedBoardCheckNamesTheField) {
  TexturedBoard t;
  EXPECT_EQ(t.Check().message(), "texture: must be CV_8UC1");
  t.texture = cv::Mat(4, 4, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(t.Check().message(), "metres_per_texel: must be in (0, 1)");
  t.metres_per_texel = 0.001;
  EXPECT_TRUE(t.Check().ok());
}

}  // namespace
}  // namespace cvbar
