// The daemon with source.kind poses: the generator's poses reach the pose
// store, the pose dump and ListObjects without a rig or a tracker.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <string>
#include <thread>

#include "server/sources/pose_generator.h"
#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::JsonArray;
using testing_util::JsonInt;

Result<DaemonConfig> PosesConfig(const std::string& source) {
  return ParseConfig("source: {" + source + "}\nstats_interval_s: 0\n", "poses.yaml");
}

TEST(PoseSource, OfflineDumpIsTheGeneratorsTruth) {
  testing_util::TempDir dir;
  Result<DaemonConfig> c = PosesConfig("kind: poses, objects: 5, fps: 1000");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  RunOptions run;
  run.offline = true;
  run.max_frames = 20;
  run.dump_poses = dir / "poses.jsonl";
  Result<std::unique_ptr<Daemon>> d = Daemon::Create(*c, run);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  const std::vector<ObjectInfo> objects = (*d)->ListObjects();
  ASSERT_EQ(objects.size(), 5u);
  EXPECT_EQ(objects[0].name, "head");
  // The Hello advertises the pose service's features.
  const std::vector<std::string> caps = (*d)->Info().capabilities;
  for (const char* c : {"clock-sync", "set-parameter", "udp-stream", "subscribe-options"})
    EXPECT_NE(std::find(caps.begin(), caps.end(), c), caps.end()) << c;
  ASSERT_TRUE((*d)->Run().ok());

  PoseGenerator truth(5);
  std::ifstream in(run.dump_poses);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    const int64_t t_ns = JsonInt(line, "t_capture_ns");
    EXPECT_EQ(t_ns, lines * 1'000'000LL);  // virtual clock, 1 kHz
    for (int i = 0; i < 5; ++i) {
      const size_t at = line.find("\"name\":\"" + truth.Info(i).name + "\"");
      ASSERT_NE(at, std::string::npos) << line;
      const std::vector<double> p = JsonArray(line, "position", at);
      ASSERT_EQ(p.size(), 3u) << line;
      const Eigen::Vector3d want = truth.Pose(i, t_ns).world_from_object.translation;
      EXPECT_NEAR(p[0], want.x(), 1e-6);
      EXPECT_NEAR(p[1], want.y(), 1e-6);
      EXPECT_NEAR(p[2], want.z(), 1e-6);
    }
    ++lines;
  }
  EXPECT_EQ(lines, 20);
}

TEST(PoseSource, ConfigErrorsNameTheKeyAndRecordIsRefused) {
  Result<DaemonConfig> bad = PosesConfig("kind: poses, objects: 0");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(),
            "poses.yaml: source.objects: must be in [1, 1000] objects, not 0");
  Result<DaemonConfig> typo = PosesConfig("kind: poses, objets: 3");
  ASSERT_FALSE(typo.ok());
  EXPECT_NE(typo.status().message().find("source.objets"), std::string::npos);

  Result<DaemonConfig> c = PosesConfig("kind: poses");
  ASSERT_TRUE(c.ok());
  RunOptions run;
  run.record = "/tmp/never.cvbrec";
  Result<std::unique_ptr<Daemon>> d = Daemon::Create(*c, run);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("--record"), std::string::npos);
}

// A UDP socket bound to 127.0.0.1:port (0: any free port), its port in
// *bound; -1 when the port is taken.
int BindUdp(int port, int* bound) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof a;
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) != 0) {
    if (fd >= 0) ::close(fd);
    return -1;
  }
  *bound = ntohs(a.sin_port);
  return fd;
}

// network.udp_port reaches the pose server the daemon starts: a port that
// is taken fails the start naming it; a free one is the one it binds.
TEST(PoseSource, TheConfiguredUdpPortIsTheOneTheServerBinds) {
  int udp_port = 0;
  const int held = BindUdp(0, &udp_port);
  ASSERT_GE(held, 0);
  const std::string port = std::to_string(udp_port);
  Result<DaemonConfig> c = ParseConfig("network: {port: 0, udp_port: " + port +
                                           "}\nsource: {kind: poses, fps: 100, realtime: true}\n"
                                           "stats_interval_s: 0\n",
                                       "udp.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  {
    Result<std::unique_ptr<Daemon>> d = Daemon::Create(*c, RunOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    const Status s = (*d)->Run();
    EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
    EXPECT_NE(s.message().find("UDP 127.0.0.1:" + port + ": address already in use"),
              std::string::npos)
        << s.ToString();
  }
  ::close(held);

  Result<std::unique_ptr<Daemon>> d = Daemon::Create(*c, RunOptions{});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  Status run;
  std::thread t([&] { run = (*d)->Run(); });
  // Bail-out only (the start takes milliseconds), not a timing assertion.
  for (int i = 0; i < 1000 && (*d)->port() == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_NE((*d)->port(), 0);
  int again = 0;
  const int fd = BindUdp(udp_port, &again);
  EXPECT_LT(fd, 0) << "the daemon did not bind UDP port " << port;
  if (fd >= 0) ::close(fd);
  (*d)->Stop();
  t.join();
  EXPECT_TRUE(run.ok()) << run.ToString();
}

}  // namespace
}  // namespace cvbar
