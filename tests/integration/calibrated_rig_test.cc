// cvbar-trackd tracks from a rig made by cvbar-calib, end to end through the
// real binaries: 20 board pairs (4 cm squares, noise, blur) seen by the
// synthetic rig's true cameras -> `cvbar-calib stereo` -> one board image per
// camera at a known place -> `cvbar-calib extrinsics` -> rig.yaml in the
// canvas frame (each camera within 2 mm and 0.1 degrees of the truth) ->
// `cvbar-trackd --offline` on a `cvbar-calib synthetic` export with that rig
// instead of the exact one: the head within a few mm of truth.jsonl. And
// `calibration: stereo.yml` directly, with and without a canvas pose.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "server/sim/synthetic_rig.h"
#include "tests/calib/synthetic_boards.h"
#include "tests/integration/process_util.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using testing_util::BinDir;
using testing_util::JsonArray;
using testing_util::RunCommand;

constexpr int kFrames = 30;

std::vector<std::string> Lines(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) lines.push_back(l);
  return lines;
}

std::string ReadAll(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// Runs cvbar-trackd --offline on `config` and returns the head's error (m)
// against truth.jsonl, mapped by world_from_truth (the truth is in the
// canvas frame), frame by frame; RMS and worst printed under `what`.
std::vector<double> HeadErrors(const std::string& dir, const std::string& config,
                               const Rigid3d& world_from_canvas, const std::string& what) {
  std::string file = what;
  for (char& ch : file)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  const std::string dump = dir + "/" + file + ".jsonl";
  testing_util::CommandResult run =
      RunCommand(BinDir() + "/cvbar-trackd --config " + config + " --offline --dump-poses " + dump +
                 " --stats-interval 0");
  EXPECT_EQ(run.exit_code, 0) << run.out;
  const std::vector<std::string> poses = Lines(dump);
  const std::vector<std::string> truth = Lines(dir + "/truth.jsonl");
  EXPECT_EQ(poses.size(), static_cast<size_t>(kFrames)) << run.out;
  std::vector<double> errors;
  double sum2 = 0, worst = 0;
  for (size_t i = 0; i < poses.size() && i < truth.size(); ++i) {
    const size_t head = poses[i].find("{\"name\":\"head\",\"tracked\":true");
    if (head == std::string::npos) continue;
    const std::vector<double> p = JsonArray(poses[i], "position", head);
    const std::vector<double> t = JsonArray(truth[i], "head");
    if (p.size() != 3 || t.size() != 3) continue;
    const double e =
        (Eigen::Vector3d(p[0], p[1], p[2]) - world_from_canvas * Eigen::Vector3d(t[0], t[1], t[2]))
            .norm();
    errors.push_back(e);
    sum2 += e * e;
    worst = std::max(worst, e);
  }
  if (!errors.empty())
    std::printf("%s: head RMS error %.2f mm, worst %.2f mm over %zu frames\n", what.c_str(),
                std::sqrt(sum2 / errors.size()) * 1e3, worst * 1e3, errors.size());
  return errors;
}

std::string PoseYaml(const Rigid3d& T) {
  const Eigen::Matrix3d R = T.RotationMatrix();
  char text[512];
  std::snprintf(text, sizeof text,
                "{R: [%.17g, %.17g, %.17g, %.17g, %.17g, %.17g, %.17g, %.17g, %.17g], "
                "t: [%.17g, %.17g, %.17g]}",
                R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2),
                T.translation.x(), T.translation.y(), T.translation.z());
  return text;
}

TEST(CalibratedRig, TrackdTracksFromARigMadeByCvbarCalib) {
  const std::string d = ::testing::TempDir() + "/cvbar_calibrated_rig_" + std::to_string(getpid());
  fs::remove_all(d);
  fs::create_directories(d + "/left");
  fs::create_directories(d + "/right");
  // The cameras `cvbar-calib synthetic` renders with (no lens distortion:
  // the ray caster has none, so the calibration must find ~0).
  const Rig truth = MakeSyntheticCameras(SyntheticRigOptions{});
  BoardSpec spec;
  spec.square_m = 0.04;
  const std::vector<testing_util::BoardPair> pairs =
      testing_util::RenderBoardPairs(truth, spec, 20, 91);
  ASSERT_EQ(pairs.size(), 20u);
  for (size_t v = 0; v < pairs.size(); ++v) {
    char name[32];
    std::snprintf(name, sizeof name, "/view_%02zu.png", v);
    ASSERT_TRUE(cv::imwrite(d + "/left" + name, pairs[v].left));
    ASSERT_TRUE(cv::imwrite(d + "/right" + name, pairs[v].right));
  }
  const std::string calib = BinDir() + "/cvbar-calib ";
  testing_util::CommandResult stereo =
      RunCommand(calib + "stereo --left '" + d + "/left/*.png' --right '" + d +
                 "/right/*.png' --board 9x6 --square 0.04 --out " + d + "/stereo.yml");
  ASSERT_EQ(stereo.exit_code, 0) << stereo.out;
  std::printf("%s", stereo.out.c_str());

  // The board held 1 m out from the canvas, facing it (and the cameras).
  Eigen::Matrix3d R;
  R << -1, 0, 0, 0, -1, 0, 0, 0, 1;  // documented in calib/extrinsics.h
  const Eigen::Vector3d centre(0.0, 0.12, 0.8);
  const Eigen::Vector3d grid_centre(4 * 0.04, 2.5 * 0.04, 0);
  const Rigid3d canvas_from_board = Rigid3d::FromMatrix(R, centre - R * grid_centre);
  for (int k = 0; k < 2; ++k) {
    const BoardView v =
        testing_util::RenderBoardInCanvas(truth.cameras[k], spec, canvas_from_board, 700 + k);
    ASSERT_TRUE(v.AllCornersInImage());
    ASSERT_TRUE(cv::imwrite(d + (k == 0 ? "/board_left.png" : "/board_right.png"), v.image));
  }
  testing_util::CommandResult extr = RunCommand(
      calib + "extrinsics --stereo " + d + "/stereo.yml --images left=" + d +
      "/board_left.png,right=" + d + "/board_right.png --board 9x6 --square 0.04 --board-at " +
      "0,0.12,0.8 --out " + d + "/calibrated.yaml");
  ASSERT_EQ(extr.exit_code, 0) << extr.out;
  std::printf("%s", extr.out.c_str());
  Result<Rig> rig = LoadRig(d + "/calibrated.yaml");
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  for (int k = 0; k < 2; ++k) {
    const double e = (rig->cameras[k].CentreInWorld() - truth.cameras[k].CentreInWorld()).norm();
    const double a = rig->cameras[k].camera_from_world.rotation.angularDistance(
                         truth.cameras[k].camera_from_world.rotation) *
                     180 / M_PI;
    std::printf("calibrated camera %d: centre error %.3f mm, rotation error %.4f deg\n", k, e * 1e3,
                a);
    EXPECT_LT(e, 0.002);
    EXPECT_LT(a, 0.1);
  }

  // Track a synthetic export with the calibrated rig instead of the exact one.
  const std::string x = d + "/export";
  testing_util::CommandResult exp =
      RunCommand(calib + "synthetic --frames " + std::to_string(kFrames) + " --out " + x);
  ASSERT_EQ(exp.exit_code, 0) << exp.out;
  fs::copy_file(d + "/calibrated.yaml", x + "/rig.yaml", fs::copy_options::overwrite_existing);
  const std::vector<double> calibrated = HeadErrors(x, x + "/tracking.yaml", Rigid3d(), "rig.yaml");
  EXPECT_GE(calibrated.size(), static_cast<size_t>(kFrames - 2));
  for (double e : calibrated) EXPECT_LT(e, 0.005);

  // calibration: stereo.yml directly, camera 1 placed by the extrinsics.
  const std::string tracking = ReadAll(x + "/tracking.yaml");
  const std::string line = "calibration: rig.yaml\n";
  ASSERT_NE(tracking.find(line), std::string::npos);
  std::string placed = tracking;
  placed.replace(placed.find(line), line.size(),
                 "calibration: ../stereo.yml\ncalibration_canvas_from_camera1: " +
                     PoseYaml(rig->cameras[0].camera_from_world.Inverse()) + "\n");
  std::ofstream(x + "/stereo_placed.yaml") << placed;
  const std::vector<double> from_stereo =
      HeadErrors(x, x + "/stereo_placed.yaml", Rigid3d(), "stereo.yml placed");
  EXPECT_GE(from_stereo.size(), static_cast<size_t>(kFrames - 2));
  for (double e : from_stereo) EXPECT_LT(e, 0.005);

  // Without a canvas pose the world is camera 1's frame.
  std::string bare = tracking;
  bare.replace(bare.find(line), line.size(), "calibration: ../stereo.yml\n");
  std::ofstream(x + "/stereo_bare.yaml") << bare;
  const std::vector<double> in_camera1 = HeadErrors(
      x, x + "/stereo_bare.yaml", truth.cameras[0].camera_from_world, "stereo.yml in camera 1");
  EXPECT_GE(in_camera1.size(), static_cast<size_t>(kFrames - 2));
  for (double e : in_camera1) EXPECT_LT(e, 0.005);
  fs::remove_all(d);
}

}  // namespace
}  // namespace cvbar
