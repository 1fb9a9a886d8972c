// The calibration file readers (calib/calibration_files.h, and the key
// checks in server/vision/camera.h): what the writers write reads back, and
// a missing, truncated, wrong-typed or wrong-sized key is one line naming the
// file and the key; a stereo file becomes a two-camera rig (5 coefficients
// only), optionally placed in the world.
#include "calib/calibration_files.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "server/vision/camera.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

using cvbar::testing_util::TempDir;

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

StereoCalibration MakeStereo(int coefficients = 5) {
  StereoCalibration c;
  c.image_size = cv::Size(640, 480);
  c.K1 = (cv::Mat_<double>(3, 3) << 600, 0, 319.5, 0, 601, 239.5, 0, 0, 1);
  c.K2 = (cv::Mat_<double>(3, 3) << 605, 0, 320.5, 0, 604, 240.5, 0, 0, 1);
  c.D1 = cv::Mat::zeros(1, coefficients, CV_64F);
  c.D1.at<double>(0, 0) = -0.2;
  c.D2 = cv::Mat::zeros(1, coefficients, CV_64F);
  c.D2.at<double>(0, 1) = 0.05;
  const double a = 0.1;  // rad about y
  c.R = (cv::Mat_<double>(3, 3) << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0,
         std::cos(a));
  c.T = (cv::Mat_<double>(3, 1) << -0.3, 0.001, 0.02);
  c.E = cv::Mat::eye(3, 3, CV_64F);
  c.F = cv::Mat::eye(3, 3, CV_64F);
  c.rms = 0.21;
  return c;
}

// The stereo file with `key`'s whole entry replaced by `entry`.
std::string WithEntry(const std::string& yaml, const std::string& key, const std::string& entry) {
  const std::regex re("(^|\\n)" + key + ":[^\\n]*(\\n[ ]+[^\\n]*)*");
  return std::regex_replace(yaml, re, "$1" + entry, std::regex_constants::format_first_only);
}

TEST(CalibrationFiles, StereoRoundTrip) {
  TempDir d;
  const StereoCalibration c = MakeStereo();
  ASSERT_TRUE(WriteStereoCalibration(c, d.File("stereo.yml")).ok());
  Result<StereoCalibration> back = LoadStereoCalibration(d.File("stereo.yml"));
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->image_size, c.image_size);
  EXPECT_EQ(cv::norm(back->K1, c.K1), 0.0);
  EXPECT_EQ(cv::norm(back->D2, c.D2), 0.0);
  EXPECT_EQ(cv::norm(back->R, c.R), 0.0);
  EXPECT_EQ(cv::norm(back->T, c.T), 0.0);
  EXPECT_EQ(back->rms, c.rms);
  EXPECT_TRUE(IsOpenCvFileStorage(d.File("stereo.yml")));
}

TEST(CalibrationFiles, CameraRoundTrip) {
  TempDir d;
  CameraCalibration c;
  c.image_size = cv::Size(800, 600);
  c.camera_matrix = (cv::Mat_<double>(3, 3) << 700, 0, 400, 0, 700, 300, 0, 0, 1);
  c.distortion_coefficients = (cv::Mat_<double>(1, 8) << -0.1, 0.01, 0, 0, 0, 0.1, 0, 0);
  c.rms = 0.3;
  c.views = {"a.png", "b.png"};
  c.per_view_rms = {0.2, 0.4};
  ASSERT_TRUE(WriteCameraCalibration(c, d.File("camera.yml")).ok());
  Result<CameraCalibration> back = LoadCameraCalibration(d.File("camera.yml"));
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->image_size, c.image_size);
  EXPECT_EQ(cv::norm(back->camera_matrix, c.camera_matrix), 0.0);
  EXPECT_EQ(cv::norm(back->distortion_coefficients, c.distortion_coefficients), 0.0);
  EXPECT_EQ(back->rms, 0.3);

  const std::string yaml = Read(d.File("camera.yml"));
  Write(d.File("bad.yml"), WithEntry(yaml, "image_height", "image_height: 0"));
  EXPECT_EQ(LoadCameraCalibration(d.File("bad.yml")).status().message(),
            d.File("bad.yml") + ": image_height: 0 px is outside [1, 32768]");
  Write(d.File("bad.yml"),
        WithEntry(yaml, "distortion_coefficients", "distortion_coefficients: 3"));
  EXPECT_EQ(LoadCameraCalibration(d.File("bad.yml")).status().message(),
            d.File("bad.yml") + ": distortion_coefficients: expected a 1x5 or 1x8 vector");
}

TEST(CalibrationFiles, StereoBadKeysAreNamed) {
  TempDir d;
  ASSERT_TRUE(WriteStereoCalibration(MakeStereo(), d.File("stereo.yml")).ok());
  const std::string yaml = Read(d.File("stereo.yml"));
  const std::string bad = d.File("bad.yml");
  struct Case {
    std::string text, message;
  };
  const std::vector<Case> cases = {
      {WithEntry(yaml, "K1", ""), "K1: missing"},
      {WithEntry(yaml, "K1", "K1: \"not a matrix\""), "K1: expected a 3x3 matrix"},
      {WithEntry(yaml, "K1",
                 "K1: !!opencv-matrix\n   rows: 3\n   cols: 2\n   dt: d\n   data: [1, 2, 3, 4, 5, "
                 "6]"),
       "K1: expected a 3x3 matrix, got 3x2"},
      {WithEntry(yaml, "T",
                 "T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [1, 2]"),
       "T: expected 3 numbers, got 2"},
      {WithEntry(yaml, "D2",
                 "D2: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d\n   data: [1, 2, 3, 4]"),
       "D2: expected a 1x5 or 1x8 vector, got 1x4"},
      {WithEntry(yaml, "image_width", "image_width: wide"),
       "image_width: expected an integer (px)"},
      {WithEntry(yaml, "image_width", "image_width: 100000"),
       "image_width: 100000 px is outside [1, 32768]"},
      {WithEntry(yaml, "rms", "rms: [1]"), "rms: expected a number"},
      {WithEntry(
           yaml, "R",
           "R: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [2, 0, 0, 0, 1, 0, "
           "0, 0, 1]"),
       "R: not a rotation matrix"},
  };
  for (const Case& c : cases) {
    Write(bad, c.text);
    const Status s = LoadStereoCalibration(bad).status();
    EXPECT_EQ(s.message(), bad + ": " + c.message) << c.text;
    EXPECT_EQ(s.message().find('\n'), std::string::npos);
  }
  // Truncated inside a key (a cut inside the last number is still a number):
  // one line naming the file, never a crash.
  for (size_t n : {size_t{0}, size_t{12}, yaml.size() / 3, yaml.size() / 2, yaml.size() - 60}) {
    Write(bad, yaml.substr(0, n));
    const Status s = LoadStereoCalibration(bad).status();
    EXPECT_FALSE(s.ok()) << n;
    EXPECT_EQ(s.message().rfind(bad + ": ", 0), 0u) << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  }
  EXPECT_EQ(LoadStereoCalibration(d.File("none.yml")).status().message(),
            d.File("none.yml") + ": cannot read the file");
}

TEST(CalibrationFiles, StereoFileBecomesARig) {
  TempDir d;
  ASSERT_TRUE(WriteStereoCalibration(MakeStereo(), d.File("stereo.yml")).ok());
  Result<OpenCvStereoFile> f = LoadOpenCvStereo(d.File("stereo.yml"));
  ASSERT_TRUE(f.ok()) << f.status().message();
  StereoRigOptions o;
  o.names = {"cam_a", "cam_b"};
  o.world_from_camera1 =
      Rigid3d::FromMatrix(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()).toRotationMatrix(),
                          Eigen::Vector3d(0.1, 0.2, 0.3));
  Result<Rig> rig = RigFromStereoFile(*f, o);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  ASSERT_EQ(rig->cameras.size(), 2u);
  EXPECT_EQ(rig->cameras[0].name, "cam_a");
  EXPECT_EQ(rig->cameras[1].name, "cam_b");
  EXPECT_NEAR((rig->cameras[0].CentreInWorld() - Eigen::Vector3d(0.1, 0.2, 0.3)).norm(), 0, 1e-12);
  // The baseline survives the move: |T| = camera 2's centre in camera 1.
  EXPECT_NEAR((rig->cameras[1].CentreInWorld() - rig->cameras[0].CentreInWorld()).norm(),
              f->T.norm(), 1e-12);
  EXPECT_EQ(rig->cameras[1].K(0, 0), 605);
  EXPECT_EQ(rig->cameras[0].distortion(0), -0.2);
  // A point in camera 1's frame lands at the same place through either path.
  const Eigen::Vector3d p_in_c1(0.05, -0.02, 1.4);
  const Eigen::Vector3d p_world = o.world_from_camera1 * p_in_c1;
  EXPECT_NEAR(((rig->cameras[1].camera_from_world * p_world) - (f->R * p_in_c1 + f->T)).norm(), 0,
              1e-12);

  // The same conversion from the in-memory struct (cvbar-calib stereo --rig-out).
  Result<Rig> from_struct = StereoRig(MakeStereo());
  ASSERT_TRUE(from_struct.ok());
  EXPECT_EQ(from_struct->cameras[1].camera_from_world.translation, f->T);

  ASSERT_TRUE(WriteStereoCalibration(MakeStereo(8), d.File("rational.yml")).ok());
  f = LoadOpenCvStereo(d.File("rational.yml"));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(RigFromStereoFile(*f).status().message(),
            "D1: 8 distortion coefficients (rational model): a rig holds the 5-coefficient model "
            "only (calibrate with --model 5)");
}

TEST(CalibrationFiles, ImageSizeMismatchNamesBoth) {
  EXPECT_TRUE(CheckImageSize("c.yml", {640, 480}, "a.png", {640, 480}).ok());
  EXPECT_EQ(CheckImageSize("c.yml", {640, 480}, "a.png", {800, 600}).message(),
            "c.yml: 640x480 px, but a.png is 800x600 px");
}

}  // namespace
}  // namespace cvbar
