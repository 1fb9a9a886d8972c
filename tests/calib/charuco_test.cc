// ChArUco boards on synthetic views with exact truth: the board picture from
// CharucoBoard::draw rendered through a distorted 640x480 camera (f 600 px)
// with blur 0.7 px and noise 2 grey levels. Corners land on the truth,
// partial views (the board partly out of the image) say which corners they
// hold and enter the calibration, which recovers the intrinsics; bad board
// options are one line naming the option.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/aruco/dictionary.hpp>

#include "calib/board_detector.h"
#include "calib/camera_calibration.h"
#include "calib/stereo_calibration.h"
#include "server/sim/board.h"
#include "server/sim/synthetic_rig.h"
#include "tests/vision/test_camera.h"

namespace cvbar {
namespace {

constexpr int kTexelsPerSquare = 100;

using testing_util::TestCamera;

BoardSpec Charuco() {
  BoardSpec b;
  EXPECT_TRUE(ParseBoardSize("charuco:8x6", &b).ok());
  b.square_m = 0.06;
  b.marker_m = 0.04;
  b.dictionary = "4X4_50";
  return b;
}

// The printed board as the renderer's texture, one square of white margin;
// its truth is every inner corner, in id order.
TexturedBoard CharucoTexture(const BoardSpec& b) {
  Result<cv::Mat> picture = DrawCharucoBoard(b, kTexelsPerSquare, kTexelsPerSquare);
  EXPECT_TRUE(picture.ok()) << picture.status().message();
  TexturedBoard t;
  t.texture = *picture;
  t.metres_per_texel = b.square_m / kTexelsPerSquare;
  t.origin_texel = Eigen::Vector2d(kTexelsPerSquare, kTexelsPerSquare);
  for (const cv::Point3f& p : BoardObjectPoints(b)) t.corners.emplace_back(p.x, p.y, p.z);
  return t;
}

// Varied whole-board poses (VariedBoardPoses of the ChArUco board: those of
// the chessboard of its inner corners, moved to its first corner at (s, s)).
std::vector<Rigid3d> CharucoPoses(const BoardSpec& b, int n, uint64_t seed) {
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(TestCamera(), b, n, seed);
  EXPECT_TRUE(poses.ok()) << poses.status().message();
  return poses.ok() ? *poses : std::vector<Rigid3d>{};
}

// The same pose moved sideways in the camera frame until the board's centre
// is at the image's left (side < 0) or right edge: about half of it out.
Rigid3d AtTheEdge(const BoardSpec& b, Rigid3d pose, int side) {
  const Eigen::Vector3d centre =
      pose * Eigen::Vector3d(b.cols * b.square_m / 2, b.rows * b.square_m / 2, 0);
  const double edge_x = side * 320.0 / 600.0 * centre.z();  // the ray through the edge column
  pose.translation.x() += edge_x - centre.x();
  return pose;
}

struct Errors {
  double rms = 0, max = 0;
};
Errors CornerErrors(const BoardObservation& v, const BoardView& truth) {
  Errors e;
  for (size_t k = 0; k < v.ids.size(); ++k) {
    const Eigen::Vector2d d =
        Eigen::Vector2d(v.corners[k].x, v.corners[k].y) - truth.corners[v.ids[k]];
    e.rms += d.squaredNorm();
    e.max = std::max(e.max, d.norm());
  }
  e.rms = std::sqrt(e.rms / std::max<size_t>(v.ids.size(), 1));
  return e;
}

TEST(Charuco, DetectedCornersMatchTheTruth) {
  const BoardSpec b = Charuco();
  const BoardRenderer r(TestCamera(), CharucoTexture(b));
  const std::vector<Rigid3d> poses = CharucoPoses(b, 8, 5);
  double worst_rms = 0;
  int whole = 0;
  double sum_sq = 0;
  for (size_t v = 0; v < poses.size(); ++v) {
    const BoardView truth = r.Render(poses[v], 100 + v);
    Result<BoardObservation> found = DetectBoardView(truth.image, b, "view");
    ASSERT_TRUE(found.ok()) << v << ": " << found.status().message();
    // Far views may lose a marker or two (2.5 px per marker bit at 1.5 m).
    EXPECT_GE(found->ids.size(), 0.7 * b.CornerCount()) << "view " << v;
    const Errors e = CornerErrors(*found, truth);
    EXPECT_LT(e.rms, 0.15) << "view " << v;
    EXPECT_LT(e.max, 0.35) << "view " << v;
    worst_rms = std::max(worst_rms, e.rms);
    sum_sq += e.rms * e.rms;
    // The whole board also comes back in id order from DetectBoard.
    Result<std::vector<cv::Point2f>> all = DetectBoard(truth.image, b, "view");
    if (static_cast<int>(found->ids.size()) < b.CornerCount()) {
      EXPECT_EQ(all.status().code(), StatusCode::kNotFound);
      continue;
    }
    ++whole;
    ASSERT_TRUE(all.ok()) << all.status().message();
    for (size_t k = 0; k < all->size(); ++k)
      EXPECT_LT((Eigen::Vector2d((*all)[k].x, (*all)[k].y) - truth.corners[k]).norm(), 0.35);
  }
  EXPECT_GE(whole, 3);
  const double rms = std::sqrt(sum_sq / poses.size());
  EXPECT_LT(rms, 0.1);
  std::printf("ChArUco corners against the truth: RMS %.4f px, worst view %.4f px\n", rms,
              worst_rms);
}

TEST(Charuco, PartialViewsSayWhichCornersTheyHold) {
  const BoardSpec b = Charuco();
  const BoardRenderer r(TestCamera(), CharucoTexture(b));
  const std::vector<Rigid3d> poses = CharucoPoses(b, 8, 9);
  int partial = 0;
  for (size_t v = 0; v < poses.size(); ++v) {
    // Push the board towards the image's right edge until some corners leave.
    const BoardView truth = r.Render(AtTheEdge(b, poses[v], v % 2 ? 1 : -1), 200 + v);
    int inside = 0;
    for (bool in : truth.corner_in_image) inside += in;
    if (inside == b.CornerCount() || inside < 12) continue;
    Result<BoardObservation> found = DetectBoardView(truth.image, b, "view");
    if (!found.ok()) {  // a far board at the edge may show too few markers
      EXPECT_EQ(found.status().code(), StatusCode::kNotFound);
      continue;
    }
    EXPECT_LT(static_cast<int>(found->ids.size()), b.CornerCount());
    EXPECT_GE(static_cast<int>(found->ids.size()), b.min_corners);
    for (int id : found->ids) EXPECT_TRUE(truth.corner_in_image[id]) << "corner " << id;
    const Errors e = CornerErrors(*found, truth);
    EXPECT_LT(e.rms, 0.15) << "view " << v;
    EXPECT_TRUE(ViewUsable(b, *found));
    EXPECT_EQ(ObjectPointsOf(b, *found).size(), found->ids.size());
    // A partial view is no whole board.
    EXPECT_EQ(DetectBoard(truth.image, b, "v.png").status().code(), StatusCode::kNotFound);
    ++partial;
  }
  EXPECT_GE(partial, 4);
}

TEST(Charuco, CalibratesTheCameraFromWholeAndPartialViews) {
  const BoardSpec b = Charuco();
  const BoardRenderer r(TestCamera(), CharucoTexture(b));
  const std::vector<Rigid3d> poses = CharucoPoses(b, 20, 13);
  std::vector<BoardObservation> views;
  int partial = 0;
  for (size_t v = 0; v < poses.size(); ++v) {
    // Every fourth view half out of the image, to the left or the right.
    const Rigid3d pose = v % 4 == 0 ? AtTheEdge(b, poses[v], v % 8 == 0 ? 1 : -1) : poses[v];
    Result<BoardObservation> found =
        DetectBoardView(r.Render(pose, 300 + v).image, b, "view " + std::to_string(v));
    if (!found.ok()) continue;
    partial += static_cast<int>(found->ids.size()) < b.CornerCount();
    views.push_back(*found);
  }
  ASSERT_GE(views.size(), 18u);
  EXPECT_GE(partial, 3);
  CameraCalibrationOptions o;
  o.board = b;
  Result<CameraCalibration> c = CalibrateCameraViews(views, cv::Size(640, 480), o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  const cv::Mat& K = c->camera_matrix;
  const double fx = K.at<double>(0, 0), fy = K.at<double>(1, 1);
  std::printf("ChArUco: %zu views (%d partial): fx %.3f fy %.3f cx %.3f cy %.3f rms %.4f px\n",
              c->views.size(), partial, fx, fy, K.at<double>(0, 2), K.at<double>(1, 2), c->rms);
  EXPECT_NEAR(fx, 600, 600 * 0.002);
  EXPECT_NEAR(fy, 600, 600 * 0.002);
  EXPECT_NEAR(K.at<double>(0, 2), 320, 1.0);
  EXPECT_NEAR(K.at<double>(1, 2), 240, 1.0);
  EXPECT_NEAR(c->distortion_coefficients.at<double>(0, 0), -0.2, 0.02);
  int kept_partial = 0;
  for (const std::vector<cv::Point2f>& corners : c->corners)
    kept_partial += static_cast<int>(corners.size()) < b.CornerCount();
  EXPECT_GE(kept_partial, 3) << "partial views must count";
}

TEST(Charuco, CommonCornersPairTheSameIds) {
  BoardObservation a, b;
  a.ids = {3, 7, 9, 12};
  a.corners = {{3, 0}, {7, 0}, {9, 0}, {12, 0}};
  b.ids = {12, 9, 4, 3};
  b.corners = {{12, 1}, {9, 1}, {4, 1}, {3, 1}};
  std::vector<int> ids;
  std::vector<cv::Point2f> in_a, in_b;
  CommonCorners(a, b, &ids, &in_a, &in_b);
  EXPECT_EQ(ids, (std::vector<int>{3, 9, 12}));
  for (size_t k = 0; k < ids.size(); ++k) {
    EXPECT_EQ(in_a[k].x, ids[k]);
    EXPECT_EQ(in_b[k], cv::Point2f(ids[k], 1));
  }
  BoardObservation common;
  common.ids = ids;
  const std::vector<cv::Point3f> object = ObjectPointsOf(Charuco(), common);
  // Corner 9 of charuco:8x6 (7 per row): column 2, row 1 -> (3 s, 2 s).
  EXPECT_FLOAT_EQ(object[1].x, 3 * 0.06f);
  EXPECT_FLOAT_EQ(object[1].y, 2 * 0.06f);
}

// The stereo rig of stereo_calibration_test.cc seeing a ChArUco board, some
// views partly out of camera 2's image: pairs use the corners both hold.
TEST(Charuco, StereoPairsUseTheCornersSeenInBoth) {
  Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  rig.cameras[0].distortion << -0.2, 0.05, 0.001, -0.001, 0;
  rig.cameras[1].distortion << -0.15, 0.03, -0.0008, 0.0005, 0;
  const Rigid3d c2_from_c1 =
      rig.cameras[1].camera_from_world * rig.cameras[0].camera_from_world.Inverse();
  const BoardSpec b = Charuco();
  const BoardRenderer left(rig.cameras[0], CharucoTexture(b)),
      right(rig.cameras[1], CharucoTexture(b));
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(rig.cameras[0], b, 60, 17);
  ASSERT_TRUE(poses.ok());
  std::vector<StereoObservation> pairs;
  int partial = 0;
  for (size_t v = 0; v < poses->size() && pairs.size() < 20; ++v) {
    const Rigid3d& c1_from_board = (*poses)[v];
    std::vector<bool> in;
    right.ProjectCorners(c2_from_c1 * c1_from_board, &in);
    int inside = 0;
    for (bool i : in) inside += i;
    if (inside < 20) continue;
    Result<BoardObservation> l = DetectBoardView(left.Render(c1_from_board, 400 + v).image, b, "l");
    Result<BoardObservation> r =
        DetectBoardView(right.Render(c2_from_c1 * c1_from_board, 500 + v).image, b, "r");
    if (!l.ok() || !r.ok()) continue;
    l->name = "left " + std::to_string(v);
    r->name = "right " + std::to_string(v);
    partial += l->ids != r->ids;
    pairs.push_back({*l, *r});
  }
  ASSERT_EQ(pairs.size(), 20u);
  EXPECT_GE(partial, 3);
  StereoCalibrationOptions o;
  o.board = b;
  Result<StereoCalibration> c = CalibrateStereoPairs(pairs, cv::Size(640, 480), o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  const double baseline = cv::norm(c->T);
  std::printf(
      "ChArUco stereo: %zu pairs (%d with different corners): baseline %.5f m, rms %.4f px\n",
      c->left_views.size(), partial, baseline, c->rms);
  EXPECT_NEAR(baseline, 0.30, 0.30 * 0.002);
  EXPECT_LT(c->rms, 0.3);
}

TEST(Charuco, BadBoardOptionsAreOneLineNamingTheOption) {
  BoardSpec b = Charuco();
  b.dictionary = "9X9_7";
  EXPECT_EQ(b.Check().message().rfind("--dictionary: '9X9_7' is not one of 4X4_50, 4X4_100", 0), 0u)
      << b.Check().message();
  b = Charuco();
  b.marker_m = 0.06;
  EXPECT_EQ(b.Check().message(),
            "--marker: a ChArUco board needs a marker size in (0, --square) m");
  b = Charuco();
  b.cols = 12;
  b.rows = 10;
  EXPECT_EQ(b.Check().message(),
            "--dictionary: a charuco:12x10 board needs 60 markers, 4X4_50 has 50");
  EXPECT_EQ(ParseBoardSize("charuco:2x5", &b).message(),
            "'charuco:2x5': ChArUco squares must be in [3, 100] each");
  EXPECT_EQ(ParseBoardSize("charuco:7", &b).message(), "'charuco:7' is not charuco:COLSxROWS");
  // The detector refuses a bad board instead of guessing.
  b = Charuco();
  b.dictionary = "nope";
  EXPECT_EQ(DetectBoardView(cv::Mat(48, 64, CV_8UC1, cv::Scalar(128)), b, "x.png").status().code(),
            StatusCode::kInvalidArgument);
  // A grey image holds no board: NOT_FOUND naming the file and the count.
  EXPECT_EQ(DetectBoardView(cv::Mat(48, 64, CV_8UC1, cv::Scalar(128)), Charuco(), "x.png")
                .status()
                .message(),
            "x.png: no charuco:8x6 board found (0 corners, need 6)");
}

// BoardSpec's dictionary table (server/sim/board_spec.h, which cannot see
// OpenCV's aruco module) is OpenCV's, index by index.
TEST(Charuco, DictionaryTableMatchesOpenCv) {
  const std::vector<std::string>& names = ArucoDictionaryNames();
  ASSERT_EQ(names.size(), 17u);
  for (int i = 0; i < static_cast<int>(names.size()); ++i) {
    EXPECT_EQ(ArucoDictionaryIndex(names[i]), i);
    const cv::Ptr<cv::aruco::Dictionary> d = cv::aruco::getPredefinedDictionary(i);
    EXPECT_EQ(ArucoDictionaryMarkers(i), d->bytesList.rows) << names[i];
    const int bits = names[i] == "ARUCO_ORIGINAL" ? 5 : names[i][0] - '0';
    EXPECT_EQ(d->markerSize, bits) << names[i];
  }
  EXPECT_EQ(ArucoDictionaryIndex("9X9_7"), -1);
}

}  // namespace
}  // namespace cvbar
