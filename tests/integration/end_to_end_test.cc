// End to end: cvbar-trackd on the synthetic rig, queried with cvbar-pose and
// rendered with cvbar-render, all as separate processes over loopback.
#include <fcntl.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

#include "server/sim/synthetic_rig.h"
#include "server/trackd/config.h"
#include "tests/integration/process_util.h"

namespace cvbar {
namespace {

using testing_util::BinDir;
using testing_util::Child;
using testing_util::JsonArray;
using testing_util::JsonInt;
using testing_util::RunCommand;

std::string ReadAll(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The embedded default, but the head's pose unfiltered, so that a single
// frame's pose can be compared with the ground truth of its instant.
std::string UnfilteredConfig() {
  std::string s = EmbeddedDefaultConfigYaml();
  const std::string from = "filter: {kind: kalman}";
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos);
  s.replace(at, from.size(), "filter: {kind: none}");
  return s;
}

class EndToEnd : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/cvbar_e2e_" + std::to_string(getpid());
    std::filesystem::create_directories(dir_);
    port_ = testing_util::FreePort();
    connect_ = "--connect 127.0.0.1:" + std::to_string(port_);
    config_ = dir_ + "/trackd.yaml";
    std::ofstream(config_) << UnfilteredConfig();
  }
  std::string Pose(const std::string& args) {
    return BinDir() + "/cvbar-pose " + connect_ + " " + args;
  }
  // Starts the daemon and waits until it answers and the head is tracked.
  std::unique_ptr<Child> StartDaemon() {
    auto d = std::make_unique<Child>(
        std::vector<std::string>{BinDir() + "/cvbar-trackd", "--config", config_, "--port",
                                 std::to_string(port_), "--stats-interval", "0"},
        dir_ + "/trackd.log");
    for (int i = 0; i < 200; ++i) {
      if (!d->running()) break;
      if (RunCommand(Pose("get head --json")).out.find("\"tracked\":true") != std::string::npos)
        break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return d;
  }

  std::string dir_, connect_, config_;
  int port_ = 0;
};

TEST_F(EndToEnd, HeadPoseMatchesGroundTruthAndStereoPairRenders) {
  auto daemon = StartDaemon();
  ASSERT_TRUE(daemon->running()) << ReadAll(dir_ + "/trackd.log");

  // One streamed frame: its seq gives the synthetic scene time (60 fps clock).
  testing_util::CommandResult watch = RunCommand(Pose("watch --count 1 --json"));
  ASSERT_EQ(watch.exit_code, 0) << watch.out;
  const long long seq = JsonInt(watch.out, "seq");
  const long long t_capture_ns = JsonInt(watch.out, "t_capture_ns");
  ASSERT_GE(seq, 0) << watch.out;
  // The frame's three host times, one clock: mid-exposure, then the daemon
  // has the set (after the exposure ends), then it is sent.
  const long long t_receive_ns = JsonInt(watch.out, "t_receive_ns");
  const long long t_publish_ns = JsonInt(watch.out, "t_publish_ns");
  EXPECT_GT(t_capture_ns, 0) << watch.out;
  EXPECT_GT(t_receive_ns, t_capture_ns) << watch.out;
  EXPECT_GE(t_publish_ns, t_receive_ns) << watch.out;
  const size_t head_at = watch.out.find("\"name\":\"head\"");
  ASSERT_NE(head_at, std::string::npos) << watch.out;
  const std::vector<double> streamed = JsonArray(watch.out, "position", head_at);
  ASSERT_EQ(streamed.size(), 3u) << watch.out;

  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  const GroundTruth truth = rig.Truth(seq / 60.0);
  const Eigen::Vector3d head_truth = truth.world_from_head.translation;
  EXPECT_LT((Eigen::Vector3d(streamed[0], streamed[1], streamed[2]) - head_truth).norm(), 0.005)
      << watch.out;

  // The same instant through a GetPose query at that capture time.
  testing_util::CommandResult get =
      RunCommand(Pose("get head --json --at " + std::to_string(t_capture_ns)));
  ASSERT_EQ(get.exit_code, 0) << get.out;
  const std::vector<double> queried = JsonArray(get.out, "position");
  ASSERT_EQ(queried.size(), 3u) << get.out;
  EXPECT_LT((Eigen::Vector3d(queried[0], queried[1], queried[2]) - head_truth).norm(), 0.005)
      << get.out << " truth " << head_truth.transpose();
  EXPECT_NE(get.out.find("\"dof\":6"), std::string::npos) << get.out;

  EXPECT_NE(RunCommand(Pose("get nosuch --json")).exit_code, 0);

  // Render one stereo pair from the tracked head on lavapipe, the head volume
  // placed 15 cm behind the canvas so that its disparity is uncrossed.
  const std::string out = dir_ + "/render";
  testing_util::CommandResult render =
      RunCommand(BinDir() + "/cvbar-render " + connect_ +
                 " --frames 1 --width 320 --height 240 --volume-center 0,0,-0.15 --out " + out);
  ASSERT_EQ(render.exit_code, 0) << render.out;
  const cv::Mat left = cv::imread(out + "/frame_0000_left.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat right = cv::imread(out + "/frame_0000_right.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(left.empty()) << render.out;
  ASSERT_FALSE(right.empty()) << render.out;
  // Not blank: a good part of each image shows the head.
  EXPECT_GT(cv::countNonZero(left > 20), static_cast<int>(left.total() / 50));
  EXPECT_GT(cv::countNonZero(right > 20), static_cast<int>(right.total() / 50));
  // The eyes see the head shifted by the disparity the eye offset predicts:
  // ipd * depth / (eye distance + depth) on the canvas, right minus left.
  const auto centroid_x = [](const cv::Mat& img) {
    const cv::Moments m = cv::moments(img, false);
    return m.m10 / m.m00;
  };
  const double canvas_px_per_m = 320 / 0.6;
  double d = 1.5;
  const size_t at = render.out.find("last head position (");
  ASSERT_NE(at, std::string::npos) << render.out;
  std::sscanf(render.out.c_str() + at, "last head position (%*f, %*f, %lf)", &d);
  const double predicted_px = 0.064 * 0.15 / (d + 0.15) * canvas_px_per_m;
  const double measured_px = centroid_x(right) - centroid_x(left);
  std::printf("stereo disparity: measured %.2f px, predicted %.2f px (eye distance %.3f m)\n",
              measured_px, predicted_px, d);
  EXPECT_GT(measured_px, 0.6 * predicted_px) << "predicted " << predicted_px << " px, d " << d;
  EXPECT_LT(measured_px, 1.4 * predicted_px) << "predicted " << predicted_px << " px, d " << d;

  EXPECT_EQ(daemon->Stop(), 0) << ReadAll(dir_ + "/trackd.log");
}

TEST_F(EndToEnd, GarbageClientIsDroppedAndOthersKeepBeingServed) {
  auto daemon = StartDaemon();
  ASSERT_TRUE(daemon->running()) << ReadAll(dir_ + "/trackd.log");
  std::mt19937 rng(7);
  for (int round = 0; round < 3; ++round) {
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port_);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    std::string junk(4096, '\0');
    for (char& c : junk) c = static_cast<char>(rng());
    (void)!write(fd, junk.data(), junk.size());
    close(fd);
  }
  testing_util::CommandResult list = RunCommand(Pose("list"));
  EXPECT_EQ(list.exit_code, 0) << list.out;
  EXPECT_NE(list.out.find("head"), std::string::npos) << list.out;
  EXPECT_TRUE(daemon->running());
  EXPECT_EQ(daemon->Stop(), 0);
}

TEST_F(EndToEnd, PortInUseIsAOneLineError) {
  auto first = StartDaemon();
  ASSERT_TRUE(first->running());
  testing_util::CommandResult second = RunCommand(BinDir() + "/cvbar-trackd --config " + config_ +
                                                  " --port " + std::to_string(port_));
  EXPECT_NE(second.exit_code, 0);
  EXPECT_NE(second.out.find("in use"), std::string::npos) << second.out;
}

TEST_F(EndToEnd, TeachingAColourUpdatesTheDaemonAndItsConfigFile) {
  // One red ball, still, at a known place: its pixels in camera 0 are known.
  std::ofstream(config_)
      << "source: {kind: synthetic, synthetic: {scenario: static}, realtime: true}\n"
         // A marker by hue alone, the case that used to be stored as an
         // unknown preset and refused at the next start.
         "markers: [{name: ball, hue: [172, 6], sat_min: 110, val_min: 60}]\n"
         "objects: [{name: ball, kind: point, markers: [ball]}]\n";
  auto daemon = std::make_unique<Child>(
      std::vector<std::string>{BinDir() + "/cvbar-trackd", "--config", config_, "--port",
                               std::to_string(port_), "--stats-interval", "0"},
      dir_ + "/trackd.log");
  bool tracked = false;
  for (int i = 0; i < 200 && !tracked && daemon->running(); ++i) {
    tracked = RunCommand(Pose("get ball --json")).out.find("\"tracked\":true") != std::string::npos;
    if (!tracked) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(tracked) << ReadAll(dir_ + "/trackd.log");

  SyntheticRig rig(SyntheticRigOptions{}, StaticMarkerScene());
  Eigen::Vector2d px;
  ASSERT_TRUE(rig.rig().cameras[0].Project({0, 0, 1.5}, &px));
  const std::string rect = std::to_string(static_cast<int>(px.x()) - 3) + "," +
                           std::to_string(static_cast<int>(px.y()) - 3) + ",7,7";
  testing_util::CommandResult teach =
      RunCommand(Pose("teach --camera 0 --rect " + rect + " --marker ball --json"));
  ASSERT_EQ(teach.exit_code, 0) << teach.out << ReadAll(dir_ + "/trackd.log");
  EXPECT_NE(teach.out.find("ball"), std::string::npos) << teach.out;

  // The fitted range is in the config file now, and the ball is still tracked.
  const std::string stored = ReadAll(config_);
  EXPECT_NE(stored.find("hue"), std::string::npos) << stored;
  EXPECT_NE(stored.find("sat_min"), std::string::npos) << stored;
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_NE(RunCommand(Pose("get ball --json")).out.find("\"tracked\":true"), std::string::npos);

  // A rectangle of plain wall teaches nothing and says why.
  testing_util::CommandResult wall =
      RunCommand(Pose("teach --camera 0 --rect 5,5,8,8 --marker ball"));
  EXPECT_NE(wall.exit_code, 0) << wall.out;
  EXPECT_EQ(daemon->Stop(), 0);

  // Teach -> restart -> the same tracking: the stored file starts the daemon
  // again and the ball is tracked with the taught colour.
  Result<DaemonConfig> stored_config = LoadConfig(config_);
  ASSERT_TRUE(stored_config.ok()) << stored_config.status().ToString() << "\n" << stored;
  ASSERT_EQ(stored_config->tracker.markers.size(), 1u);
  const double taught_hue_min = std::atof(
      teach.out.substr(teach.out.find("\"hue_min\":") + std::string("\"hue_min\":").size())
          .c_str());
  EXPECT_NEAR(stored_config->tracker.markers[0].colour.hue_min, taught_hue_min, 1e-3);
  daemon = std::make_unique<Child>(
      std::vector<std::string>{BinDir() + "/cvbar-trackd", "--config", config_, "--port",
                               std::to_string(port_), "--stats-interval", "0"},
      dir_ + "/trackd2.log");
  tracked = false;
  for (int i = 0; i < 200 && !tracked && daemon->running(); ++i) {
    tracked = RunCommand(Pose("get ball --json")).out.find("\"tracked\":true") != std::string::npos;
    if (!tracked) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(tracked) << ReadAll(dir_ + "/trackd2.log");
  EXPECT_EQ(daemon->Stop(), 0);
}

TEST(Trackd, BadConfigNamesTheField) {
  const std::string path = ::testing::TempDir() + "/bad_trackd.yaml";
  std::ofstream(path) << "pipeline:\n  motion: {history_x: 3, still_y: 5}\n";
  testing_util::CommandResult r = RunCommand(BinDir() + "/cvbar-trackd --config " + path);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find(path + ": pipeline.motion.still_y"), std::string::npos) << r.out;
  testing_util::CommandResult missing =
      RunCommand(BinDir() + "/cvbar-trackd --config /nonexistent.yaml");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.out.find("/nonexistent.yaml: cannot read config file"), std::string::npos);
}

TEST(Trackd, RenderRejectsUnreadableVolume) {
  testing_util::CommandResult r =
      RunCommand(BinDir() + "/cvbar-render --head 0,0,1 --volume /nonexistent.nii.gz --out " +
                 ::testing::TempDir());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("/nonexistent.nii.gz"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace cvbar
