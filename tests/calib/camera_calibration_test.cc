// cvbar-calib camera on synthetic boards with exact truth: 20 views of a
// 9x6 board through a distorted 640x480 camera, noise 2 grey levels, blur
// 0.7 px. Intrinsics recovered within tolerance, outlier views rejected by
// name, bad input one line and no file, the YAML read back by OpenCV, and
// the real binary run on PNG files.
#include "calib/camera_calibration.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "server/sim/board.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"
#include "tests/vision/test_camera.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

BoardSpec Board() {
  BoardSpec b;
  b.square_m = 0.04;
  return b;
}

using cvbar::testing_util::TempDir;

// The 20 views, rendered once for every test; also written as PNGs.
class CameraCalibrationTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    const BoardSpec spec = Board();
    BoardRenderOptions o;
    o.noise_sigma = 2;
    o.blur_sigma_px = 0.7;
    const BoardRenderer r(testing_util::TestCamera(), spec, o);
    Result<std::vector<Rigid3d>> poses = VariedBoardPoses(r.camera(), spec, 20, 2024);
    ASSERT_TRUE(poses.ok());
    images_ = new std::vector<cv::Mat>;
    for (size_t v = 0; v < poses->size(); ++v) {
      images_->push_back(r.Render((*poses)[v], 1000 + v).image);
      ASSERT_TRUE(cv::imwrite(ViewPath(v), images_->back()));
    }
  }
  static void TearDownTestSuite() {
    delete images_;
    delete dir_;
  }
  static std::string ViewPath(size_t v) {
    char name[32];
    std::snprintf(name, sizeof name, "/view_%02zu.png", v);
    return dir_->path() + name;
  }
  static std::vector<BoardObservation> Detect() {
    std::vector<BoardObservation> out;
    for (size_t v = 0; v < images_->size(); ++v) {
      Result<std::vector<cv::Point2f>> c = DetectBoard((*images_)[v], Board(), ViewPath(v));
      EXPECT_TRUE(c.ok()) << c.status().message();
      out.push_back({ViewPath(v), c.ok() ? *c : std::vector<cv::Point2f>{}, {}});
    }
    return out;
  }
  static CameraCalibrationOptions Options() {
    CameraCalibrationOptions o;
    o.board = Board();
    return o;
  }
  static TempDir* dir_;
  static std::vector<cv::Mat>* images_;
};
TempDir* CameraCalibrationTest::dir_ = nullptr;
std::vector<cv::Mat>* CameraCalibrationTest::images_ = nullptr;

TEST_F(CameraCalibrationTest, RecoversTheIntrinsics) {
  Result<CameraCalibration> c = CalibrateCameraViews(Detect(), cv::Size(640, 480), Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  const cv::Mat& K = c->camera_matrix;
  const double fx = K.at<double>(0, 0), fy = K.at<double>(1, 1), cx = K.at<double>(0, 2),
               cy = K.at<double>(1, 2);
  std::printf("fx %.3f (%.4f %%) fy %.3f (%.4f %%) cx %.3f cy %.3f rms %.4f px, k1 %.4f k2 %.4f\n",
              fx, 100 * (fx - 600) / 600, fy, 100 * (fy - 600) / 600, cx, cy, c->rms,
              c->distortion_coefficients.at<double>(0, 0),
              c->distortion_coefficients.at<double>(0, 1));
  EXPECT_NEAR(fx, 600, 600 * 0.002);
  EXPECT_NEAR(fy, 600, 600 * 0.002);
  EXPECT_NEAR(cx, 320, 1.0);
  EXPECT_NEAR(cy, 240, 1.0);
  EXPECT_LT(c->rms, 0.3);
  EXPECT_NEAR(c->distortion_coefficients.at<double>(0, 0), -0.2, 0.02);
  EXPECT_EQ(c->views.size(), 20u);
  EXPECT_TRUE(c->rejected.empty());
}

TEST_F(CameraCalibrationTest, RejectsACorruptedViewByName) {
  std::vector<BoardObservation> views = Detect();
  // View 7's right half moved by 5 px: no board pose explains it.
  for (size_t k = 0; k < views[7].corners.size(); ++k)
    if (k % 9 >= 5) views[7].corners[k].x += 5;
  Result<CameraCalibration> c = CalibrateCameraViews(views, cv::Size(640, 480), Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->rejected.size(), 1u);
  EXPECT_EQ(c->rejected[0].name, ViewPath(7));
  EXPECT_NE(c->rejected[0].reason.find("view RMS"), std::string::npos);
  EXPECT_EQ(c->views.size(), 19u);
  EXPECT_LT(c->rms, 0.3);
}

TEST_F(CameraCalibrationTest, AWrongBoardImageIsSkippedByName) {
  TempDir d;
  for (size_t v = 0; v < 8; ++v)
    fs::copy_file(ViewPath(v), d.path() + ViewPath(v).substr(dir_->path().size()));
  // view_03 becomes a 7x5 board: no 9x6 board in it.
  BoardSpec other;
  other.cols = 7;
  other.rows = 5;
  other.square_m = 0.04;
  const BoardRenderer r(testing_util::TestCamera(), other, BoardRenderOptions{2, 0.7, 2});
  ASSERT_TRUE(
      cv::imwrite(d.path() + "/view_03.png",
                  r.Render(Rigid3d::Translation(Eigen::Vector3d(-0.1, -0.08, 0.8)), 3).image));
  CameraCalibrationOptions o = Options();
  o.images = d.path() + "/*.png";
  o.out = d.path() + "/camera.yml";
  Result<CameraCalibration> c = RunCameraCalibration(o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->rejected.size(), 1u);
  EXPECT_EQ(c->rejected[0].name, d.path() + "/view_03.png");
  EXPECT_EQ(c->rejected[0].reason, "no 9x6 board found");
  EXPECT_EQ(c->views.size(), 7u);
}

TEST_F(CameraCalibrationTest, WritesTheDocumentedYaml) {
  TempDir d;
  CameraCalibrationOptions o = Options();
  o.images = dir_->path() + "/view_0*.png";
  o.out = d.path() + "/camera.yml";
  o.report = d.path() + "/report.png";
  Result<CameraCalibration> c = RunCameraCalibration(o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  cv::FileStorage f(o.out, cv::FileStorage::READ);
  ASSERT_TRUE(f.isOpened());
  cv::Mat K, D, per_view;
  f["camera_matrix"] >> K;
  f["distortion_coefficients"] >> D;
  f["per_view_rms"] >> per_view;
  EXPECT_EQ(cv::norm(K, c->camera_matrix, cv::NORM_INF), 0);
  EXPECT_EQ(D.cols, 5);
  EXPECT_EQ(static_cast<int>(f["image_width"]), 640);
  EXPECT_EQ(static_cast<int>(f["image_height"]), 480);
  EXPECT_DOUBLE_EQ(static_cast<double>(f["rms"]), c->rms);
  EXPECT_EQ(per_view.cols, 10);
  ASSERT_EQ(f["views"].size(), 10u);
  EXPECT_EQ(static_cast<std::string>(f["views"][0]), ViewPath(0));
  const cv::Mat report = cv::imread(o.report);
  EXPECT_EQ(report.cols, 640);
  // Rational model: eight coefficients.
  o.model = DistortionModel::kRational8;
  Result<CameraCalibration> rational = RunCameraCalibration(o);
  ASSERT_TRUE(rational.ok()) << rational.status().message();
  cv::FileStorage g(o.out, cv::FileStorage::READ);
  g["distortion_coefficients"] >> D;
  EXPECT_EQ(D.cols, 8);
}

TEST_F(CameraCalibrationTest, BadInputIsOneLineAndWritesNothing) {
  TempDir d;
  const std::string out = d.path() + "/camera.yml";
  auto run = [&](const std::string& glob) {
    CameraCalibrationOptions o = Options();
    o.images = glob;
    o.out = out;
    return RunCameraCalibration(o).status();
  };
  // No file matches.
  Status s = run(d.path() + "/none_*.png");
  EXPECT_EQ(s.message(), "--images '" + d.path() + "/none_*.png': no file matches");
  // Too few views: 3 with a board, one without.
  fs::create_directory(d.path() + "/few");
  for (size_t v = 0; v < 3; ++v)
    fs::copy_file(ViewPath(v), d.path() + "/few/v" + std::to_string(v) + ".png");
  cv::imwrite(d.path() + "/few/v3.png", cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  s = run(d.path() + "/few/*.png");
  EXPECT_EQ(s.message(), "too few views: 3 of 4 images show a 9x6 board (none in " + d.path() +
                             "/few/v3.png), need 5");
  // Mixed sizes.
  fs::create_directory(d.path() + "/mixed");
  for (size_t v = 0; v < 5; ++v)
    fs::copy_file(ViewPath(v), d.path() + "/mixed/v" + std::to_string(v) + ".png");
  cv::imwrite(d.path() + "/mixed/v5.png", cv::Mat(240, 320, CV_8UC1, cv::Scalar(128)));
  s = run(d.path() + "/mixed/*.png");
  EXPECT_EQ(s.message(),
            d.path() + "/mixed/v5.png: 320x240, but " + d.path() + "/mixed/v0.png is 640x480");
  // Unreadable file.
  fs::create_directory(d.path() + "/bad");
  fs::copy_file(ViewPath(0), d.path() + "/bad/v0.png");
  std::ofstream(d.path() + "/bad/v1.png") << "not a png";
  s = run(d.path() + "/bad/*.png");
  EXPECT_EQ(s.message(), d.path() + "/bad/v1.png: cannot read the image");
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(d.path()))
    EXPECT_EQ(e.path().filename().string().find("camera.yml"), std::string::npos) << e.path();
}

TEST_F(CameraCalibrationTest, TheBinaryCalibratesPngFiles) {
  TempDir d;
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string out = d.path() + "/camera.yml";
  testing_util::CommandResult r = testing_util::RunCommand(
      bin + " camera --images '" + dir_->path() + "/*.png' --board 9x6 --square 0.04 --out " + out);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("20 views, 640x480: fx 6"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rms 0."), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(out));
  // Bad input: one line on stderr, exit 1, no file.
  r = testing_util::RunCommand(bin + " camera --images '" + d.path() +
                               "/x*.png' --board 9x6 --square 0.04 --out " + d.path() + "/c.yml");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-calib: --images '" + d.path() + "/x*.png': no file matches\n");
  EXPECT_FALSE(fs::exists(d.path() + "/c.yml"));
  // Usage error: exit 2.
  r = testing_util::RunCommand(bin + " camera --images a --board 9y6 --out x.yml");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-calib: --board: '9y6' is not COLSxROWS (see --help)\n");
}

}  // namespace
}  // namespace cvbar
