// cvbar-calib extrinsics on synthetic views with exact truth: the synthetic
// rig's two cameras (with lens distortion added) are calibrated from 20 board
// pairs (4 cm squares, noise, blur), then one view per camera of a board at a
// known place moves the calibrated rig into the canvas frame: each camera's
// centre within 2 mm and rotation within 0.1 degrees of the truth. Bad input
// through the real binary: one line, exit 1, no output file.
#include "calib/extrinsics.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "calib/calibration_files.h"
#include "calib/stereo_calibration.h"
#include "server/sim/synthetic_rig.h"
#include "tests/calib/synthetic_boards.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using testing_util::BinDir;
using testing_util::RunCommand;

constexpr double kSquare = 0.04;

using cvbar::testing_util::TempDir;

Rig TruthRig() {
  Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  rig.cameras[0].distortion << -0.2, 0.05, 0.001, -0.001, 0;
  rig.cameras[1].distortion << -0.15, 0.03, -0.0008, 0.0005, 0;
  return rig;
}

BoardSpec Board() {
  BoardSpec b;
  b.square_m = kSquare;
  return b;
}

// Held 1 m out, facing the canvas (and the cameras mounted at its top edge).
BoardPlacement Placement() {
  BoardPlacement p;
  p.centre_in_canvas = {0.0, 0.10, 1.0};
  p.faces_canvas = true;
  p.rotation_deg = 5;
  return p;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream s(text);
  for (std::string l; std::getline(s, l);) out.push_back(l);
  return out;
}

class ExtrinsicsTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    const Rig truth = TruthRig();
    const std::vector<testing_util::BoardPair> pairs =
        testing_util::RenderBoardPairs(truth, Board(), 20, 77);
    ASSERT_EQ(pairs.size(), 20u);
    std::vector<StereoObservation> obs;
    for (size_t v = 0; v < pairs.size(); ++v) {
      StereoObservation p;
      p.left.name = "left" + std::to_string(v);
      p.right.name = "right" + std::to_string(v);
      Result<std::vector<cv::Point2f>> l = DetectBoard(pairs[v].left, Board(), p.left.name);
      Result<std::vector<cv::Point2f>> r = DetectBoard(pairs[v].right, Board(), p.right.name);
      ASSERT_TRUE(l.ok() && r.ok()) << v;
      p.left.corners = *l;
      p.right.corners = *r;
      obs.push_back(p);
    }
    StereoCalibrationOptions o;
    o.board = Board();
    Result<StereoCalibration> c = CalibrateStereoPairs(obs, cv::Size(640, 480), o);
    ASSERT_TRUE(c.ok()) << c.status().message();
    ASSERT_TRUE(WriteStereoCalibration(*c, dir_->File("stereo.yml")).ok());
    Result<Rig> rig = StereoRig(*c);
    ASSERT_TRUE(rig.ok());
    calibrated_ = new Rig(*rig);
    const Rigid3d canvas_from_board = CanvasFromBoard(Placement(), Board());
    for (int k = 0; k < 2; ++k) {
      const BoardView v =
          testing_util::RenderBoardInCanvas(truth.cameras[k], Board(), canvas_from_board, 500 + k);
      ASSERT_TRUE(v.AllCornersInImage()) << k;
      ASSERT_TRUE(cv::imwrite(dir_->File(k == 0 ? "left.png" : "right.png"), v.image));
    }
  }
  static void TearDownTestSuite() {
    delete calibrated_;
    delete dir_;
  }
  static std::vector<ExtrinsicsView> Views() {
    std::vector<ExtrinsicsView> views;
    for (int k = 0; k < 2; ++k) {
      const std::string f = dir_->File(k == 0 ? "left.png" : "right.png");
      const cv::Mat grey = cv::imread(f, cv::IMREAD_GRAYSCALE);
      Result<std::vector<cv::Point2f>> corners = DetectBoard(grey, Board(), f);
      EXPECT_TRUE(corners.ok()) << corners.status().message();
      if (!corners.ok()) return {};
      OrderBoardCorners(grey, Board(), &*corners);
      views.push_back({k, f, *corners});
    }
    return views;
  }
  // Largest centre (m) and rotation (deg) error of a rig against the truth.
  static void Errors(const Rig& rig, double* centre_m, double* rotation_deg) {
    const Rig truth = TruthRig();
    *centre_m = *rotation_deg = 0;
    for (int k = 0; k < 2; ++k) {
      const double e = (rig.cameras[k].CentreInWorld() - truth.cameras[k].CentreInWorld()).norm();
      const double a = rig.cameras[k].camera_from_world.rotation.angularDistance(
                           truth.cameras[k].camera_from_world.rotation) *
                       180 / M_PI;
      std::printf("  camera %d: centre error %.3f mm, rotation error %.4f deg\n", k, e * 1e3, a);
      *centre_m = std::max(*centre_m, e);
      *rotation_deg = std::max(*rotation_deg, a);
    }
  }
  std::string Calib() const { return BinDir() + "/cvbar-calib extrinsics "; }
  std::string Args() const {
    return "--board 9x6 --square 0.04 --board-at 0,0.10,1.0 --board-rotation 5 --images left=" +
           dir_->File("left.png") + ",right=" + dir_->File("right.png");
  }
  static TempDir* dir_;
  static Rig* calibrated_;
};
TempDir* ExtrinsicsTest::dir_ = nullptr;
Rig* ExtrinsicsTest::calibrated_ = nullptr;

TEST(CanvasFromBoard, PlacementsAreAsDocumented) {
  const BoardSpec b = Board();  // 9x6, 4 cm: inner grid 0.32 x 0.20 m
  BoardPlacement on;
  on.centre_in_canvas = {0.1, -0.05, 0};
  Rigid3d T = CanvasFromBoard(on, b);
  // The first corner is top left for the viewer, rows go right, columns down.
  EXPECT_TRUE((T * Eigen::Vector3d::Zero()).isApprox(Eigen::Vector3d(-0.06, 0.05, 0), 1e-12));
  EXPECT_TRUE(T.RotationMatrix().col(0).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE(T.RotationMatrix().col(1).isApprox(-Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE(T.RotationMatrix().col(2).isApprox(-Eigen::Vector3d::UnitZ(), 1e-12));  // into it
  on.rotation_deg = 90;  // rows now go up
  EXPECT_TRUE(
      CanvasFromBoard(on, b).RotationMatrix().col(0).isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  BoardPlacement facing;
  facing.centre_in_canvas = {0, 0, 1};
  facing.faces_canvas = true;
  T = CanvasFromBoard(facing, b);
  EXPECT_TRUE((T * Eigen::Vector3d::Zero()).isApprox(Eigen::Vector3d(0.16, 0.10, 1), 1e-12));
  EXPECT_TRUE(T.RotationMatrix().col(2).isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_NEAR(T.RotationMatrix().determinant(), 1, 1e-12);
}

TEST_F(ExtrinsicsTest, ReversedCornersAreReordered) {
  const std::vector<ExtrinsicsView> views = Views();
  ASSERT_EQ(views.size(), 2u);
  const cv::Mat grey = cv::imread(views[0].image, cv::IMREAD_GRAYSCALE);
  std::vector<cv::Point2f> reversed(views[0].corners.rbegin(), views[0].corners.rend());
  OrderBoardCorners(grey, Board(), &reversed);
  EXPECT_EQ(reversed, views[0].corners);
  // A mirrored grid (each row reversed; the other mirror is this turned by
  // 180 degrees) too.
  std::vector<cv::Point2f> mirrored = views[0].corners;
  for (int j = 0; j < 6; ++j) std::reverse(mirrored.begin() + 9 * j, mirrored.begin() + 9 * j + 9);
  OrderBoardCorners(grey, Board(), &mirrored);
  EXPECT_EQ(mirrored, views[0].corners);
  std::reverse(mirrored.begin(), mirrored.end());
  for (int j = 0; j < 6; ++j) std::reverse(mirrored.begin() + 9 * j, mirrored.begin() + 9 * j + 9);
  OrderBoardCorners(grey, Board(), &mirrored);
  EXPECT_EQ(mirrored, views[0].corners);
  // And the kept order is the true one: corner 0 where the truth projects it.
  const Rig truth = TruthRig();
  BoardRenderer r(truth.cameras[0], Board());
  std::vector<bool> in;
  const std::vector<Eigen::Vector2d> exact = r.ProjectCorners(
      truth.cameras[0].camera_from_world * CanvasFromBoard(Placement(), Board()), &in);
  EXPECT_LT(std::hypot(exact[0].x() - views[0].corners[0].x, exact[0].y() - views[0].corners[0].y),
            0.5);
}

TEST_F(ExtrinsicsTest, JointRecoversTheRigInTheCanvasFrame) {
  Result<ExtrinsicsResult> r =
      EstimateExtrinsics(*calibrated_, Views(), Board(), Placement(), /*independent=*/false);
  ASSERT_TRUE(r.ok()) << r.status().message();
  double centre = 0, rotation = 0;
  std::printf("joint (written):\n");
  Errors(r->rig, &centre, &rotation);
  EXPECT_LT(centre, 0.002);
  EXPECT_LT(rotation, 0.1);
  // The relative pose is the calibration's: the baseline is kept exactly.
  EXPECT_NEAR((r->rig.cameras[1].CentreInWorld() - r->rig.cameras[0].CentreInWorld()).norm(),
              calibrated_->cameras[1].CentreInWorld().norm(), 1e-9);
  double ind_centre = 0, ind_rotation = 0;
  std::printf("independent:\n");
  Errors(r->independent, &ind_centre, &ind_rotation);
  EXPECT_LT(ind_centre, 0.005);
  EXPECT_LT(ind_rotation, 0.2);
  for (const ExtrinsicsCamera& c : r->cameras) {
    std::printf("  %s: rms %.4f px (independent %.4f px), modes differ by %.3f mm %.4f deg\n",
                c.name.c_str(), c.rms_px, c.independent_rms_px, c.disagreement_m * 1e3,
                c.disagreement_deg);
    EXPECT_GT(c.rms_px, 0);
    EXPECT_LT(c.rms_px, 0.5);                          // corner noise is ~0.1 px
    EXPECT_LE(c.independent_rms_px, c.rms_px + 1e-9);  // it has 6 more parameters per camera
    EXPECT_LT(c.disagreement_m, 0.005);
  }
}

TEST_F(ExtrinsicsTest, JointCarriesACameraWithoutAnImage) {
  std::vector<ExtrinsicsView> views = Views();
  ASSERT_EQ(views.size(), 2u);
  views.pop_back();
  EXPECT_EQ(EstimateExtrinsics(*calibrated_, {views[0], views[0]}, Board(), Placement(), false)
                .status()
                .message(),
            views[0].image + ": a second view of camera 'left'");
  Result<ExtrinsicsResult> joint =
      EstimateExtrinsics(*calibrated_, views, Board(), Placement(), false);
  ASSERT_TRUE(joint.ok()) << joint.status().message();
  EXPECT_LT(joint->cameras[1].rms_px, 0);
  double centre = 0, rotation = 0;
  std::printf("joint from camera 0's image alone:\n");
  Errors(joint->rig, &centre, &rotation);
  EXPECT_LT(centre, 0.005);
  Result<ExtrinsicsResult> ind =
      EstimateExtrinsics(*calibrated_, views, Board(), Placement(), true);
  EXPECT_EQ(ind.status().message(),
            "extrinsics: camera 'right' has no image (the independent mode needs one per camera)");
}

TEST_F(ExtrinsicsTest, BinaryWritesTheRigFromStereoYml) {
  for (const char* mode : {"", " --independent"}) {
    const std::string out = dir_->File(std::string("rig") + (*mode ? "_ind" : "") + ".yaml");
    testing_util::CommandResult run = RunCommand(Calib() + "--stereo " + dir_->File("stereo.yml") +
                                                 " " + Args() + mode + " --out " + out);
    ASSERT_EQ(run.exit_code, 0) << run.out;
    std::printf("%s", run.out.c_str());
    EXPECT_NE(run.out.find("camera left: centre"), std::string::npos) << run.out;
    EXPECT_NE(run.out.find("joint vs independent"), std::string::npos) << run.out;
    Result<Rig> rig = LoadRig(out);
    ASSERT_TRUE(rig.ok()) << rig.status().message();
    double centre = 0, rotation = 0;
    Errors(*rig, &centre, &rotation);
    EXPECT_LT(centre, *mode ? 0.005 : 0.002);
    EXPECT_LT(rotation, *mode ? 0.2 : 0.1);
  }
  // From the rig file too, images in camera order.
  ASSERT_TRUE(SaveRig(*calibrated_, dir_->File("calibrated.yaml")).ok());
  testing_util::CommandResult run = RunCommand(
      Calib() + "--rig " + dir_->File("calibrated.yaml") +
      " --board 9x6 --square 0.04 --board-at 0,0.10,1.0 --board-rotation 5 --images " +
      dir_->File("left.png") + "," + dir_->File("right.png") + " --out " + dir_->File("rig2.yaml"));
  ASSERT_EQ(run.exit_code, 0) << run.out;
  EXPECT_TRUE(LoadRig(dir_->File("rig2.yaml")).ok());
}

TEST_F(ExtrinsicsTest, BadInputIsOneLineAndNoFile) {
  std::ifstream in(dir_->File("stereo.yml"));
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string yaml = ss.str();
  std::ofstream(dir_->File("truncated.yml")) << yaml.substr(0, yaml.size() / 2);
  std::string wrong = yaml;
  wrong.replace(wrong.find("image_width:"), std::string("image_width:").size(),
                "image_width: wide\nignored:");
  std::ofstream(dir_->File("wrong.yml")) << wrong;
  cv::imwrite(dir_->File("blank.png"), cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  cv::Mat big;
  cv::resize(cv::imread(dir_->File("right.png"), cv::IMREAD_GRAYSCALE), big, cv::Size(800, 600));
  cv::imwrite(dir_->File("big.png"), big);
  const std::string board = "--board 9x6 --square 0.04 --board-at 0,0.10,1.0 ";
  const std::string left = dir_->File("left.png"), right = dir_->File("right.png");
  struct Case {
    std::string args, message;
  };
  const std::vector<Case> cases = {
      {"--stereo " + dir_->File("truncated.yml") + " " + Args(),
       dir_->File("truncated.yml") + ": "},
      {"--stereo " + dir_->File("wrong.yml") + " " + Args(),
       dir_->File("wrong.yml") + ": image_width: expected an integer (px)"},
      {"--stereo " + dir_->File("stereo.yml") + " " + board + "--images left=" + left +
           ",middle=" + right,
       "--images: " + right + ": no camera named 'middle' in " + dir_->File("stereo.yml") +
           " (cameras: left, right)"},
      {"--stereo " + dir_->File("stereo.yml") + " " + board + "--images left=" + left +
           ",right=" + dir_->File("blank.png"),
       dir_->File("blank.png") + ": no 9x6 board found (camera 'right')"},
      {"--stereo " + dir_->File("stereo.yml") + " " + board + "--images left=" + left +
           ",right=" + dir_->File("big.png"),
       dir_->File("stereo.yml") + " (camera 'right'): 640x480 px, but " + dir_->File("big.png") +
           " is 800x600 px"},
  };
  for (const Case& c : cases) {
    const std::string out = dir_->File("bad_out.yaml");
    testing_util::CommandResult run = RunCommand(Calib() + c.args + " --out " + out);
    EXPECT_EQ(run.exit_code, 1) << run.out;
    const std::vector<std::string> lines = Lines(run.out);
    ASSERT_EQ(lines.size(), 1u) << run.out;
    EXPECT_EQ(lines[0].rfind("cvbar-calib: " + c.message, 0), 0u) << lines[0];
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

}  // namespace
}  // namespace cvbar
