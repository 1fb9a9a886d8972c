// cvbar-calib stereo on synthetic pairs with exact truth: the synthetic rig's
// two cameras (640x480, f 600 px, 0.30 m baseline, converging) with lens
// distortion added, 20 board poses in view of both, noise 2 grey levels,
// blur 0.7 px, 4 cm squares. The pair is recovered within tolerance, the
// seed's Table-3 distance test passes, the YAML and the rig file read back,
// bad input is one line and no file, and the real binary runs on PNGs.
#include "calib/stereo_calibration.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "server/sim/board.h"
#include "server/sim/synthetic_rig.h"
#include "tests/calib/rig_scenes.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

constexpr int kPairs = 20;
constexpr double kSquare = 0.04;

using cvbar::testing_util::TempDir;

// The synthetic rig's pair, with different lens distortion on each.
Rig TruthRig() {
  Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  rig.cameras[0].distortion << -0.2, 0.05, 0.001, -0.001, 0;
  rig.cameras[1].distortion << -0.15, 0.03, -0.0008, 0.0005, 0;
  return rig;
}

// x_in_camera2 = camera2_from_camera1 * x_in_camera1.
Rigid3d TruthCamera2FromCamera1() {
  const Rig rig = TruthRig();
  return rig.cameras[1].camera_from_world * rig.cameras[0].camera_from_world.Inverse();
}

double RotationErrorDeg(const cv::Mat& R, const Rigid3d& truth) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = R.at<double>(i, j);
  return Eigen::AngleAxisd(r * truth.RotationMatrix().transpose()).angle() * 180 / M_PI;
}

class StereoCalibrationTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    fs::create_directory(dir_->path() + "/left");
    fs::create_directory(dir_->path() + "/right");
    const Rig rig = TruthRig();
    const BoardSpec spec = Board();
    BoardRenderOptions o;
    o.noise_sigma = 2;
    o.blur_sigma_px = 0.7;
    const BoardRenderer left(rig.cameras[0], spec, o), right(rig.cameras[1], spec, o);
    // Poses for camera 1; keep those camera 2 sees whole too.
    Result<std::vector<Rigid3d>> poses = VariedBoardPoses(rig.cameras[0], spec, 600, 77);
    ASSERT_TRUE(poses.ok()) << poses.status().message();
    const Rigid3d c2_from_c1 = TruthCamera2FromCamera1();
    pairs_ = new std::vector<StereoObservation>;
    for (const Rigid3d& c1_from_board : *poses) {
      if (pairs_->size() == kPairs) break;
      const Rigid3d c2_from_board = c2_from_c1 * c1_from_board;
      if (!BoardFits(rig.cameras[1], spec, c2_from_board)) continue;
      const size_t v = pairs_->size();
      StereoObservation p;
      p.left.name = ViewPath("left", v);
      p.right.name = ViewPath("right", v);
      const cv::Mat l = left.Render(c1_from_board, 2000 + v).image;
      const cv::Mat r = right.Render(c2_from_board, 3000 + v).image;
      ASSERT_TRUE(cv::imwrite(p.left.name, l));
      ASSERT_TRUE(cv::imwrite(p.right.name, r));
      Result<std::vector<cv::Point2f>> lc = DetectBoard(l, Board(), p.left.name);
      Result<std::vector<cv::Point2f>> rc = DetectBoard(r, Board(), p.right.name);
      ASSERT_TRUE(lc.ok() && rc.ok()) << p.left.name;
      p.left.corners = *lc;
      p.right.corners = *rc;
      pairs_->push_back(p);
    }
    ASSERT_EQ(pairs_->size(), static_cast<size_t>(kPairs));
  }
  static void TearDownTestSuite() {
    delete pairs_;
    delete dir_;
  }
  static std::string ViewPath(const std::string& side, size_t v) {
    char name[32];
    std::snprintf(name, sizeof name, "/view_%02zu.png", v);
    return dir_->path() + "/" + side + name;
  }
  static BoardSpec Board() {
    BoardSpec b;
    b.square_m = kSquare;
    return b;
  }
  static StereoCalibrationOptions Options() {
    StereoCalibrationOptions o;
    o.board = Board();
    return o;
  }
  static TempDir* dir_;
  static std::vector<StereoObservation>* pairs_;
};
TempDir* StereoCalibrationTest::dir_ = nullptr;
std::vector<StereoObservation>* StereoCalibrationTest::pairs_ = nullptr;

TEST_F(StereoCalibrationTest, RecoversThePair) {
  Result<StereoCalibration> c = CalibrateStereoPairs(*pairs_, cv::Size(640, 480), Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  const Rigid3d truth = TruthCamera2FromCamera1();
  const double baseline = cv::norm(c->T);
  const double rotation_deg = RotationErrorDeg(c->R, truth);
  std::printf(
      "baseline %.5f m (%.4f %%), rotation error %.4f deg, rms %.4f px (fixed %.4f, "
      "joint %.4f, %s)\n",
      baseline, 100 * (baseline - 0.30) / 0.30, rotation_deg, c->rms, c->rms_fixed, c->rms_joint,
      c->refined ? "refined kept" : "fixed kept");
  EXPECT_NEAR(baseline, 0.30, 0.30 * 0.002);
  EXPECT_LT(rotation_deg, 0.05);
  EXPECT_LT(c->rms, 0.3);
  EXPECT_LE(c->rms, c->rms_fixed);
  for (const cv::Mat* K : {&c->K1, &c->K2}) {
    const double fx = K->at<double>(0, 0), fy = K->at<double>(1, 1), cx = K->at<double>(0, 2),
                 cy = K->at<double>(1, 2);
    std::printf("fx %.3f (%.4f %%) fy %.3f (%.4f %%) cx %.3f cy %.3f px\n", fx,
                100 * (fx - 600) / 600, fy, 100 * (fy - 600) / 600, cx, cy);
    EXPECT_NEAR(fx, 600, 600 * 0.002);
    EXPECT_NEAR(fy, 600, 600 * 0.002);
    EXPECT_NEAR(cx, 319.5, 1.0);
    EXPECT_NEAR(cy, 239.5, 1.0);
  }
  EXPECT_EQ(c->left_views.size(), static_cast<size_t>(kPairs));
  EXPECT_TRUE(c->rejected.empty());
}

// The seed's Table 3: two corners 6 squares apart, triangulated from
// undistorted pixels with the calibrated pair, in every pair.
TEST_F(StereoCalibrationTest, TriangulatedDistancesMatchTheBoard) {
  Result<StereoCalibration> c = CalibrateStereoPairs(*pairs_, cv::Size(640, 480), Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  cv::Mat P1 = cv::Mat::zeros(3, 4, CV_64F), Rt;
  c->K1.copyTo(P1.colRange(0, 3));
  cv::hconcat(c->R, c->T, Rt);
  const cv::Mat P2 = c->K2 * Rt;
  const int cols = Board().cols, a = 3 * cols + 1, b = 3 * cols + 7;  // (1, 3) and (7, 3)
  const double truth_m = 6 * kSquare;
  std::vector<double> errors;  // metres
  for (const StereoObservation& p : *pairs_) {
    std::vector<cv::Point2f> l = {p.left.corners[a], p.left.corners[b]};
    std::vector<cv::Point2f> r = {p.right.corners[a], p.right.corners[b]};
    cv::undistortPoints(std::vector<cv::Point2f>(l), l, c->K1, c->D1, cv::noArray(), c->K1);
    cv::undistortPoints(std::vector<cv::Point2f>(r), r, c->K2, c->D2, cv::noArray(), c->K2);
    cv::Mat X;
    cv::triangulatePoints(P1, P2, l, r, X);
    X.convertTo(X, CV_64F);
    cv::Vec3d q[2];
    for (int k = 0; k < 2; ++k)
      q[k] = cv::Vec3d(X.at<double>(0, k), X.at<double>(1, k), X.at<double>(2, k)) /
             X.at<double>(3, k);
    errors.push_back(cv::norm(q[0] - q[1]) - truth_m);
  }
  double mean_abs = 0, mean = 0, sq = 0;
  for (double e : errors) mean_abs += std::abs(e), mean += e;
  mean_abs /= errors.size();
  mean /= errors.size();
  for (double e : errors) sq += (e - mean) * (e - mean);
  const double sd = std::sqrt(sq / (errors.size() - 1));
  std::printf(
      "Table 3 (synthetic): %zu pairs, mean |error| %.4f %% (%.3f mm), mean %.3f mm, "
      "sd %.3f mm over %.0f mm\n",
      errors.size(), 100 * mean_abs / truth_m, 1000 * mean_abs, 1000 * mean, 1000 * sd,
      1000 * truth_m);
  EXPECT_LT(mean_abs / truth_m, 0.005);
  EXPECT_EQ(errors.size(), static_cast<size_t>(kPairs));
}

TEST_F(StereoCalibrationTest, APairWithoutBothBoardsIsSkippedByName) {
  std::vector<StereoObservation> pairs(pairs_->begin(), pairs_->begin() + 8);
  pairs[3].right.corners.clear();
  Result<StereoCalibration> c = CalibrateStereoPairs(pairs, cv::Size(640, 480), Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->rejected.size(), 1u);
  EXPECT_EQ(c->rejected[0].name, ViewPath("left", 3) + " + " + ViewPath("right", 3));
  EXPECT_EQ(c->rejected[0].reason, "no 9x6 board in the right image");
  EXPECT_EQ(c->left_views.size(), 7u);
}

TEST_F(StereoCalibrationTest, ACorruptedPairIsRejectedByName) {
  std::vector<StereoObservation> pairs = *pairs_;
  // Pair 5's right corners move 3 px right (as if the board moved between
  // the two exposures): each view alone stays a fine board view, but the
  // pair no longer fits the others' geometry (pair RMS ~0.65 px, the rest
  // < 0.15 px), so a 0.3 px floor rejects it.
  for (cv::Point2f& p : pairs[5].right.corners) p.x += 3;
  StereoCalibrationOptions o = Options();
  o.max_view_error_px = 0.3;
  Result<StereoCalibration> c = CalibrateStereoPairs(pairs, cv::Size(640, 480), o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_GE(c->rejected.size(), 1u);
  EXPECT_EQ(c->rejected[0].name, ViewPath("left", 5) + " + " + ViewPath("right", 5));
  EXPECT_NE(c->rejected[0].reason.find("pair RMS"), std::string::npos) << c->rejected[0].reason;
  EXPECT_NEAR(cv::norm(c->T), 0.30, 0.30 * 0.002);
  EXPECT_LT(c->rms, 0.3);
  EXPECT_EQ(c->left_views.size() + c->rejected.size(), static_cast<size_t>(kPairs));
}

TEST_F(StereoCalibrationTest, WritesTheDocumentedYamlAndARigTheTrackerLoads) {
  TempDir d;
  StereoCalibrationOptions o = Options();
  o.left = dir_->path() + "/left/*.png";
  o.right = dir_->path() + "/right/*.png";
  o.out = d.path() + "/stereo.yml";
  o.rig_out = d.path() + "/rig.yaml";
  Result<StereoCalibration> c = RunStereoCalibration(o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  cv::FileStorage f(o.out, cv::FileStorage::READ);
  ASSERT_TRUE(f.isOpened());
  std::vector<std::string> keys = f.root().keys();
  EXPECT_EQ(keys, (std::vector<std::string>{"K1", "D1", "K2", "D2", "R", "T", "E", "F",
                                            "image_width", "image_height", "rms"}));
  cv::Mat K1, T, D2;
  f["K1"] >> K1;
  f["T"] >> T;
  f["D2"] >> D2;
  EXPECT_EQ(cv::norm(K1, c->K1, cv::NORM_INF), 0);
  EXPECT_EQ(T.rows, 3);
  EXPECT_EQ(D2.cols, 5);
  EXPECT_EQ(static_cast<int>(f["image_width"]), 640);
  EXPECT_DOUBLE_EQ(static_cast<double>(f["rms"]), c->rms);

  Result<Rig> rig = LoadRig(o.rig_out);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  ASSERT_EQ(rig->cameras.size(), 2u);
  EXPECT_EQ(rig->cameras[0].name, "left");
  EXPECT_LT(rig->cameras[0].camera_from_world.translation.norm(), 1e-12);  // world = camera 1
  const Rigid3d got =
      rig->cameras[1].camera_from_world * rig->cameras[0].camera_from_world.Inverse();
  const Rigid3d truth = TruthCamera2FromCamera1();
  const double t_err = (got.translation - truth.translation).norm();
  const double r_err =
      Eigen::AngleAxisd(got.RotationMatrix() * truth.RotationMatrix().transpose()).angle() * 180 /
      M_PI;
  std::printf("rig: relative translation error %.3f mm, rotation %.4f deg\n", 1000 * t_err, r_err);
  EXPECT_LT(t_err, 0.002);
  EXPECT_LT(r_err, 0.05);
  EXPECT_NEAR(rig->cameras[1].K(0, 0), 600, 600 * 0.002);
  EXPECT_NEAR(rig->cameras[0].distortion(0), -0.2, 0.02);
}

TEST_F(StereoCalibrationTest, BadInputIsOneLineAndWritesNothing) {
  TempDir d;
  const std::string out = d.path() + "/stereo.yml", rig_out = d.path() + "/rig.yaml";
  auto run = [&](const std::string& left, const std::string& right) {
    StereoCalibrationOptions o = Options();
    o.left = left;
    o.right = right;
    o.out = out;
    o.rig_out = rig_out;
    return RunStereoCalibration(o).status();
  };
  // Mismatched counts.
  Status s = run(dir_->path() + "/left/*.png", dir_->path() + "/right/view_0*.png");
  EXPECT_EQ(s.message(),
            "--left matches 20 files but --right matches 10: pairs are matched in sorted order");
  // No pair with the board in both: the right images are blank.
  fs::create_directory(d.path() + "/blank");
  for (size_t v = 0; v < 6; ++v)
    cv::imwrite(d.path() + "/blank/v" + std::to_string(v) + ".png",
                cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  s = run(dir_->path() + "/left/view_0[0-5].png", d.path() + "/blank/*.png");
  EXPECT_EQ(s.message(), "too few pairs: 0 of 6 with a 9x6 board in both, need 5");
  // Unreadable file.
  fs::create_directory(d.path() + "/bad");
  fs::copy_file(ViewPath("right", 0), d.path() + "/bad/v0.png");
  std::ofstream(d.path() + "/bad/v1.png") << "not a png";
  s = run(dir_->path() + "/left/view_0[01].png", d.path() + "/bad/*.png");
  EXPECT_EQ(s.message(), d.path() + "/bad/v1.png: cannot read the image");
  // No match.
  s = run(d.path() + "/none_*.png", d.path() + "/bad/*.png");
  EXPECT_EQ(s.message(), "--left '" + d.path() + "/none_*.png': no file matches");
  for (const auto& e : fs::directory_iterator(d.path())) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find("stereo.yml"), std::string::npos) << name;
    EXPECT_EQ(name.find("rig.yaml"), std::string::npos) << name;
  }
  // The rig file holds the 5-coefficient model only.
  StereoCalibrationOptions o = Options();
  o.model = DistortionModel::kRational8;
  o.rig_out = rig_out;
  EXPECT_EQ(o.Check().message(),
            "--rig-out: a rig file holds the 5-coefficient model only (--model 5)");
}

TEST_F(StereoCalibrationTest, TheBinaryCalibratesPngPairs) {
  TempDir d;
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string out = d.path() + "/stereo.yml", rig = d.path() + "/rig.yaml";
  testing_util::CommandResult r =
      testing_util::RunCommand(bin + " stereo --left '" + dir_->path() + "/left/*.png' --right '" +
                               dir_->path() + "/right/*.png' --board 9x6 --square 0.04 --out " +
                               out + " --rig-out " + rig + " --report " + d.path() + "/stereo.png");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("20 pairs, 640x480: baseline 0.3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rms 0."), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(out));
  EXPECT_TRUE(LoadRig(rig).ok());
  // The report: both cameras side by side.
  const cv::Mat report = cv::imread(d.path() + "/stereo.png");
  EXPECT_EQ(report.cols, 2 * 640);
  EXPECT_GT(report.rows, 480);
  // The rig checks out with the tool's own check-rig.
  r = testing_util::RunCommand(bin + " check-rig " + rig);
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("baseline left-right: 0.3"), std::string::npos) << r.out;
  // Bad input: one line, exit 1, no file.
  r = testing_util::RunCommand(bin + " stereo --left '" + dir_->path() + "/left/*.png' --right '" +
                               dir_->path() + "/right/view_1*.png' --square 0.04 --out " +
                               d.path() + "/s.yml");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out,
            "cvbar-calib: --left matches 20 files but --right matches 10: pairs are matched in "
            "sorted order\n");
  EXPECT_FALSE(fs::exists(d.path() + "/s.yml"));
  // Usage error: exit 2.
  r = testing_util::RunCommand(bin + " stereo --left a --right b --model 7 --out x.yml");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-calib: --model: '7' is not 5 or rational8 (see --help)\n");
}

// The same PNGs through `cvbar-calib rig` (left/ and right/ are its camera
// subfolders, views matched by file name): the bundle adjustment recovers
// the pair, is no worse than cv::stereoCalibrate on the same corners, and
// writes a rig the tracker loads and a report.
TEST_F(StereoCalibrationTest, TheRigCommandBundleAdjustsTheSamePngPairs) {
  TempDir d;
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string rig = d.path() + "/rig.yaml", report = d.path() + "/rig.png";
  testing_util::CommandResult r =
      testing_util::RunCommand(bin + " rig --images " + dir_->path() +
                               " --board 9x6 --square 0.04 --out " + rig + " --report " + report);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  std::printf("%s", r.out.c_str());
  double ba = -1, opencv = -1;
  const size_t at = r.out.find("same corners: bundle adjustment ");
  ASSERT_NE(at, std::string::npos) << r.out;
  ASSERT_EQ(std::sscanf(r.out.c_str() + at,
                        "same corners: bundle adjustment %lf px, cv::stereoCalibrate %lf px", &ba,
                        &opencv),
            2);
  EXPECT_LE(ba, opencv + 1e-4);
  EXPECT_LT(ba, 0.3);
  Result<Rig> loaded = LoadRig(rig);
  ASSERT_TRUE(loaded.ok()) << loaded.status().message();
  ASSERT_EQ(loaded->cameras.size(), 2u);
  EXPECT_EQ(loaded->cameras[0].name, "left");
  const Rigid3d got =
      loaded->cameras[1].camera_from_world * loaded->cameras[0].camera_from_world.Inverse();
  const Rigid3d want = TruthCamera2FromCamera1();
  EXPECT_NEAR(got.translation.norm() / want.translation.norm(), 1.0, 0.002);
  EXPECT_LT(got.rotation.angularDistance(want.rotation) * 180 / M_PI, 0.05);
  const cv::Mat png = cv::imread(report);
  EXPECT_GT(png.cols, 600);
  // A folder with a single camera subfolder is one line, exit 1, no rig.
  fs::create_directory(d.path() + "/one");
  fs::create_directory(d.path() + "/one/left");
  fs::copy_file(ViewPath("left", 0), d.path() + "/one/left/view_00.png");
  r = testing_util::RunCommand(bin + " rig --images " + d.path() + "/one --square 0.04 --out " +
                               d.path() + "/r2.yaml");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-calib: --images " + d.path() +
                       "/one: 1 camera subfolders, need 2 or more (one per camera)\n");
  EXPECT_FALSE(fs::exists(d.path() + "/r2.yaml"));
}

}  // namespace
}  // namespace cvbar
