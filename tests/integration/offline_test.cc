// cvbar-trackd --offline over the synthetic rig, image sequences and
// recordings: the pose dump format, determinism, record -> replay.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/integration/process_util.h"

namespace cvbar {
namespace {

using testing_util::BinDir;
using testing_util::JsonArray;
using testing_util::JsonInt;
using testing_util::RunCommand;

std::vector<std::string> Lines(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) lines.push_back(l);
  return lines;
}

std::string Dir(const std::string& name) {
  const std::string d = ::testing::TempDir() + "/cvbar_offline_" + name + std::to_string(getpid());
  std::filesystem::create_directories(d);
  return d;
}

TEST(Offline, SyntheticDumpIsCompleteAndDeterministic) {
  const std::string d = Dir("det");
  const std::string cmd = BinDir() + "/cvbar-trackd --offline --frames 120 --stats-interval 0";
  ASSERT_EQ(RunCommand(cmd + " --dump-poses " + d + "/a.jsonl").exit_code, 0);
  ASSERT_EQ(RunCommand(cmd + " --dump-poses " + d + "/b.jsonl").exit_code, 0);
  const std::vector<std::string> a = Lines(d + "/a.jsonl");
  ASSERT_EQ(a.size(), 120u);
  EXPECT_EQ(a, Lines(d + "/b.jsonl"));
  int tracked = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(JsonInt(a[i], "seq"), static_cast<long long>(i)) << a[i];
    EXPECT_NE(a[i].find("\"t_capture_ns\":"), std::string::npos);
    const size_t head = a[i].find("{\"name\":\"head\",\"tracked\":true");
    if (head != std::string::npos) {
      ++tracked;
      EXPECT_EQ(JsonArray(a[i], "position", head).size(), 3u);
      EXPECT_EQ(JsonArray(a[i], "orientation", head).size(), 4u);
    }
  }
  EXPECT_GE(tracked, 115) << a.front();
}

TEST(Offline, ReplayOfARecordingGivesTheSamePosesBitForBit) {
  const std::string d = Dir("rec");
  const std::string trackd = BinDir() + "/cvbar-trackd --offline --stats-interval 0";
  testing_util::CommandResult rec = RunCommand(trackd + " --frames 60 --record " + d +
                                               "/run.cvbrec --dump-poses " + d + "/live.jsonl");
  ASSERT_EQ(rec.exit_code, 0) << rec.out;
  for (const char* name : {"replay1", "replay2"}) {
    testing_util::CommandResult rep = RunCommand(
        trackd + " --replay " + d + "/run.cvbrec --dump-poses " + d + "/" + name + ".jsonl");
    ASSERT_EQ(rep.exit_code, 0) << rep.out;
  }
  const std::vector<std::string> live = Lines(d + "/live.jsonl");
  ASSERT_EQ(live.size(), 60u);
  EXPECT_EQ(live, Lines(d + "/replay1.jsonl"));
  EXPECT_EQ(live, Lines(d + "/replay2.jsonl"));

  // A truncated recording is reported, not replayed silently.
  std::filesystem::resize_file(d + "/run.cvbrec",
                               std::filesystem::file_size(d + "/run.cvbrec") / 2);
  testing_util::CommandResult bad =
      RunCommand(trackd + " --replay " + d + "/run.cvbrec --dump-poses " + d + "/bad.jsonl");
  EXPECT_NE(bad.out.find("run.cvbrec"), std::string::npos) << bad.out;
  // It ends the run with an error naming the frame, after tracking and
  // dumping every frame set before the damage.
  EXPECT_EQ(bad.exit_code, 1) << bad.out;
  EXPECT_NE(bad.out.find("frame "), std::string::npos) << bad.out;
  const std::vector<std::string> before_damage = Lines(d + "/bad.jsonl");
  EXPECT_GT(before_damage.size(), 10u);
  EXPECT_LT(before_damage.size(), 60u);
  for (size_t i = 0; i < before_damage.size(); ++i) EXPECT_EQ(before_damage[i], live[i]);

  // A live daemon (server on, paced in real time) on the same damaged file
  // ends too, instead of retrying the same frame forever.
  testing_util::Child daemon({BinDir() + "/cvbar-trackd", "--replay", d + "/run.cvbrec", "--port",
                              "0", "--stats-interval", "0"},
                             d + "/live_damaged.log");
  EXPECT_TRUE(daemon.WaitExit(30)) << "a live daemon kept retrying a damaged recording";
  EXPECT_EQ(daemon.Stop(), 1);
}

// An image missing in the middle of a sequence is named and ends the run
// with an error, where the run used to end there silently with exit 0.
TEST(Offline, ImageMissingInTheMiddleOfASequenceIsNamed) {
  const std::string d = Dir("gap");
  testing_util::CommandResult exp =
      RunCommand(BinDir() + "/cvbar-calib synthetic --frames 20 --out " + d);
  ASSERT_EQ(exp.exit_code, 0) << exp.out;
  ASSERT_TRUE(std::filesystem::remove(d + "/frames/cam1_0012.png"));
  testing_util::CommandResult run =
      RunCommand(BinDir() + "/cvbar-trackd --config " + d +
                 "/tracking.yaml --offline --dump-poses " + d + "/poses.jsonl --stats-interval 0");
  EXPECT_EQ(run.exit_code, 1) << run.out;
  EXPECT_NE(run.out.find("cam1_0012.png"), std::string::npos) << run.out;
  EXPECT_EQ(Lines(d + "/poses.jsonl").size(), 12u) << run.out;
}

// A live --dump-poses is streamed: the lines are on disk while the daemon
// runs, and a crash (SIGKILL) loses none of the finished ones.
TEST(Offline, LivePoseDumpIsStreamedAndSurvivesACrash) {
  const std::string d = Dir("stream");
  testing_util::Child daemon({BinDir() + "/cvbar-trackd", "--port", "0", "--stats-interval", "0",
                              "--dump-poses", d + "/live.jsonl"},
                             d + "/trackd.log");
  size_t lines = 0;
  for (int i = 0; i < 400 && lines < 30 && daemon.running(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    lines = Lines(d + "/live.jsonl").size();
  }
  ASSERT_TRUE(daemon.running());
  EXPECT_GE(lines, 30u) << "no pose lines on disk while the daemon runs";
  daemon.Kill();
  const std::vector<std::string> after = Lines(d + "/live.jsonl");
  ASSERT_GE(after.size(), lines);
  for (size_t i = 0; i < after.size(); ++i) {
    if (i > 0) {
      EXPECT_GT(JsonInt(after[i], "seq"), JsonInt(after[i - 1], "seq"));
    }
    ASSERT_GE(after[i].size(), 3u);
    EXPECT_EQ(after[i].substr(after[i].size() - 3), "}]}") << "line " << i << " is cut";
  }
}

TEST(Offline, ImageSequenceWithCalibrationTracksTheHead) {
  const std::string d = Dir("images");
  testing_util::CommandResult exp =
      RunCommand(BinDir() + "/cvbar-calib synthetic --frames 30 --out " + d);
  ASSERT_EQ(exp.exit_code, 0) << exp.out;
  testing_util::CommandResult run =
      RunCommand(BinDir() + "/cvbar-trackd --config " + d +
                 "/tracking.yaml --offline --dump-poses " + d + "/poses.jsonl --stats-interval 0");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const std::vector<std::string> poses = Lines(d + "/poses.jsonl");
  const std::vector<std::string> truth = Lines(d + "/truth.jsonl");
  ASSERT_EQ(poses.size(), 30u) << run.out;
  ASSERT_EQ(truth.size(), 30u);
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    const size_t head = poses[i].find("{\"name\":\"head\",\"tracked\":true");
    if (head == std::string::npos) continue;
    const std::vector<double> p = JsonArray(poses[i], "position", head);
    const std::vector<double> t = JsonArray(truth[i], "head");
    ASSERT_EQ(p.size(), 3u);
    ASSERT_EQ(t.size(), 3u);
    const double e = (Eigen::Vector3d(p[0], p[1], p[2]) - Eigen::Vector3d(t[0], t[1], t[2])).norm();
    EXPECT_LT(e, 0.005) << "frame " << i;
    sum += e;
    ++n;
  }
  EXPECT_GE(n, 28);
  if (n) std::printf("image sequence: head error %.2f mm mean over %d frames\n", sum / n * 1e3, n);
}

}  // namespace
}  // namespace cvbar
