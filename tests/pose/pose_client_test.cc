#include "client/pose/pose_client.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <thread>

#include "server/base/clock.h"
#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using nettest::FakePoseService;
using nettest::MakeFrame;
using nettest::WaitUntil;

// A port nobody listens on: bound by a server that then stops.
int DeadPort(PoseService* service) {
  PoseServer s(service, {.port = 0});
  CVBAR_CHECK(s.Start().ok());
  const int port = s.port();
  s.Stop();
  return port;
}

class PoseClientTest : public ::testing::Test {
 protected:
  void StartServer(int port = 0) {
    server_ = std::make_unique<PoseServer>(&service_, PoseServer::Options{.port = port});
    Status s = server_->Start();
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
  PoseClient::Options Opts() const {
    return {.host = "127.0.0.1", .port = server_->port(), .client_name = "client-test"};
  }

  FakePoseService service_;
  std::unique_ptr<PoseServer> server_;
};

TEST_F(PoseClientTest, ConnectionRefusedIsUnavailableWithAClearMessage) {
  const int port = DeadPort(&service_);
  PoseClient c({.host = "127.0.0.1", .port = port});
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.message(),
            "cannot connect to 127.0.0.1:" + std::to_string(port) + ": connection refused");
  EXPECT_FALSE(c.connected());
  Result<ObjectPose> r = c.GetPose("head");
  EXPECT_EQ(r.status().code(), StatusCode::kUnavailable);
}

TEST_F(PoseClientTest, OptionsCheckNamesTheField) {
  PoseClient c({.port = 0});
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("pose_client.port"), std::string::npos) << s.message();
  EXPECT_NE(PoseClient::Options{.query_timeout_ms = 0}.Check().message().find("query_timeout_ms"),
            std::string::npos);
}

TEST_F(PoseClientTest, NotACvbarServerTimesOutWaitingForHello) {
  // A listener that accepts (via the kernel backlog) but never speaks.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(fd, 4), 0);
  socklen_t len = sizeof addr;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  PoseClient c({.host = "127.0.0.1", .port = ntohs(addr.sin_port), .connect_timeout_ms = 100});
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kDeadlineExceeded) << s.ToString();
  EXPECT_NE(s.message().find("no Hello"), std::string::npos) << s.message();
  EXPECT_FALSE(c.connected());
  ::close(fd);
}

TEST_F(PoseClientTest, NextFrameNeedsASubscription) {
  StartServer();
  PoseClient c(Opts());
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_EQ(c.NextFrame(10).status().code(), StatusCode::kFailedPrecondition);
}

TEST_F(PoseClientTest, NextFrameReturnsTheNewestAndTimesOutWithoutANewerOne) {
  StartServer();
  PoseClient c(Opts());
  ASSERT_TRUE(c.Connect().ok());
  ASSERT_TRUE(c.Subscribe().ok());
  ASSERT_TRUE(c.ListObjects().ok());  // the server has seen Subscribe
  for (uint64_t seq = 1; seq <= 5; ++seq) server_->Publish(MakeFrame(seq));
  // Frames are queued before the reply to a later query, so after it all five are here.
  ASSERT_TRUE(c.GetStats().ok());
  Result<PoseFrame> f = c.NextFrame(0);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 5u);  // 1..4 dropped
  Result<PoseFrame> none = c.NextFrame(30);
  EXPECT_EQ(none.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_TRUE(c.connected());
  server_->Publish(MakeFrame(6));
  f = c.NextFrame(5000);
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->seq, 6u);
}

TEST_F(PoseClientTest, LateReplyToATimedOutQueryIsNotMistakenForTheNextOne) {
  StartServer();
  service_.slow_ms = 300;
  PoseClient::Options o = Opts();
  o.query_timeout_ms = 50;
  PoseClient c(o);
  ASSERT_TRUE(c.Connect().ok());
  Result<ObjectPose> slow = c.GetPose("slow");
  EXPECT_EQ(slow.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_NE(slow.status().message().find("GetPose"), std::string::npos);
  EXPECT_TRUE(c.connected());
  // The server answers "slow" late, then this query; the client must match ids.
  Result<ObjectPose> head = Status(StatusCode::kUnknown, "not yet");
  ASSERT_TRUE(WaitUntil([&] {
    head = c.GetPose("head");
    return head.ok();
  }));
  EXPECT_EQ(head->name, "head");
}

TEST_F(PoseClientTest, ReconnectAfterServerRestartRestoresTheSubscription) {
  StartServer();
  const int port = server_->port();
  PoseClient c(Opts());
  ASSERT_TRUE(c.Connect().ok());
  ASSERT_TRUE(c.Subscribe().ok());
  ASSERT_TRUE(c.ListObjects().ok());
  server_->Publish(MakeFrame(1));
  ASSERT_TRUE(c.NextFrame(5000).ok());

  server_.reset();  // daemon goes away
  Result<PoseFrame> lost = c.NextFrame(1000);
  EXPECT_EQ(lost.status().code(), StatusCode::kUnavailable) << lost.status().ToString();
  EXPECT_FALSE(c.connected());
  EXPECT_EQ(c.Reconnect().code(), StatusCode::kUnavailable);  // still down

  StartServer(port);  // daemon restarts on the same port
  Status s = c.Reconnect();
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(c.server_info().server_name, "fake-trackd");
  ASSERT_TRUE(c.ListObjects().ok());
  server_->Publish(MakeFrame(1));  // seq restarts with the daemon
  Result<PoseFrame> f = c.NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 1u);
}

TEST_F(PoseClientTest, AutoReconnectHidesARestart) {
  StartServer();
  const int port = server_->port();
  PoseClient::Options o = Opts();
  o.auto_reconnect = true;
  PoseClient c(o);
  ASSERT_TRUE(c.Connect().ok());
  ASSERT_TRUE(c.Subscribe().ok());
  ASSERT_TRUE(c.GetPose("head").ok());
  server_.reset();
  StartServer(port);
  Result<ObjectPose> head = c.GetPose("head");  // dials again by itself
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
  server_->Publish(MakeFrame(42));
  Result<PoseFrame> f = c.NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 42u);
}

TEST_F(PoseClientTest, CloseThenConnectStartsAFreshSession) {
  StartServer();
  PoseClient c(Opts());
  ASSERT_TRUE(c.Connect().ok());
  ASSERT_TRUE(c.Subscribe().ok());
  c.Close();
  EXPECT_FALSE(c.connected());
  EXPECT_EQ(c.GetStats().status().code(), StatusCode::kUnavailable);
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_EQ(c.NextFrame(10).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
}

// A client whose clock runs `offset_ns` ahead of the daemon's (same host, so
// the truth is known exactly): daemon = client - offset_ns.
PoseClient::Options ShiftedClock(PoseClient::Options o, int64_t offset_ns) {
  o.now_ns = [offset_ns] { return MonotonicNowNs() + offset_ns; };
  return o;
}

TEST_F(PoseClientTest, ClockOffsetIsRecoveredWithinTwoTenthsOfAMillisecond) {
  StartServer();
  for (const int64_t shift : {int64_t{3'700'000'000}, int64_t{-250'000'000}}) {
    PoseClient c(ShiftedClock(Opts(), shift));
    ASSERT_TRUE(c.Connect().ok());
    const ClockEstimate e = c.clock();
    ASSERT_TRUE(e.valid());
    EXPECT_EQ(e.samples, 9);  // Hello + the burst of 8
    const int64_t error = e.offset_ns - (-shift);
    EXPECT_LE(std::llabs(error), 200'000) << "shift " << shift << ": offset " << e.offset_ns;
    EXPECT_LE(std::llabs(error), e.uncertainty_ns + 1) << "the bound must hold";
    EXPECT_GE(e.rtt_ns, 0);
    // The helpers invert each other and map to the daemon's clock.
    const int64_t client_now = c.NowNs();
    EXPECT_EQ(c.ToClientTime(c.ToDaemonTime(client_now)), client_now);
    EXPECT_LE(c.ToDaemonTime(client_now), MonotonicNowNs() + 200'000);  // not in the future
  }
}

TEST_F(PoseClientTest, GetPoseAtClientTimeMapsToTheDaemonClock) {
  StartServer();
  const int64_t shift = 3'700'000'000;
  PoseClient c(ShiftedClock(Opts(), shift));
  ASSERT_TRUE(c.Connect().ok());
  // The fake extrapolates with velocity from kRefNs: the same daemon time,
  // asked on either clock, gives the same position (within 0.2 ms of motion).
  const int64_t daemon_t = nettest::kRefNs + 2'000'000'000;
  Result<ObjectPose> direct = c.GetPose("head", daemon_t);
  Result<ObjectPose> mapped = c.GetPoseAtClientTime("head", daemon_t + shift);
  ASSERT_TRUE(direct.ok() && mapped.ok());
  const double speed = direct->velocity_in_world.norm();
  EXPECT_LE((mapped->world_from_object.translation - direct->world_from_object.translation).norm(),
            speed * 0.2e-3 + 1e-12);
  // Unmapped, the 3.7 s shift would be 3.7 s of motion.
  Result<ObjectPose> wrong = c.GetPose("head", daemon_t + shift);
  ASSERT_TRUE(wrong.ok());
  EXPECT_GT((wrong->world_from_object.translation - direct->world_from_object.translation).norm(),
            speed * 3.0);
}

TEST_F(PoseClientTest, ClockSyncRepeatsWhileTheCallerWaits) {
  StartServer();
  PoseClient::Options o = Opts();
  o.clock_sync_burst = 2;
  o.clock_sync_interval_ms = 20;
  PoseClient c(o);
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_EQ(c.clock().samples, 3);
  ASSERT_TRUE(c.Subscribe().ok());
  // Nothing is published: NextFrame waits, and meanwhile exchanges go on.
  EXPECT_TRUE(WaitUntil([&] {
    (void)c.NextFrame(30);
    return c.clock().samples > 5;
  }));
  EXPECT_TRUE(c.connected());
}

TEST_F(PoseClientTest, NewOptionsAreChecked) {
  PoseClient::Options o;
  o.max_rate_hz = -1;
  EXPECT_NE(o.Check().message().find("pose_client.max_rate_hz"), std::string::npos);
  o = {};
  o.udp_port = 65536;
  EXPECT_NE(o.Check().message().find("pose_client.udp_port"), std::string::npos);
  o = {};
  o.objects = {""};
  EXPECT_NE(o.Check().message().find("pose_client.objects"), std::string::npos);
  o = {};
  o.clock_sync_interval_ms = -1;
  EXPECT_NE(o.Check().message().find("pose_client.clock_sync_interval_ms"), std::string::npos);
}

// With tokens in force the client authenticates on every dial, so a daemon
// restart stays hidden behind auto_reconnect, subscription included.
TEST(PoseClientAuth, ReconnectAuthenticatesAgain) {
  const std::string path =
      ::testing::TempDir() + "/pose_client_tokens_" + std::to_string(::getpid());
  std::remove(path.c_str());
  std::FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fputs("read read-token-0123456789 viewer\n", f);
  std::fclose(f);
  ::chmod(path.c_str(), 0600);
  FakePoseService service;
  PoseServer::Options so{.bind_address = "0.0.0.0", .port = 0};
  so.token_file = path;
  auto server = std::make_unique<PoseServer>(&service, so);
  ASSERT_TRUE(server->Start().ok());
  so.port = server->port();
  PoseClient c({.host = "127.0.0.1",
                .port = so.port,
                .auto_reconnect = true,
                .token = "read-token-0123456789"});
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_TRUE(c.server_info().auth_required);
  EXPECT_EQ(c.role(), "read");
  // Authenticated before the burst: every exchange was answered (a ClockSync
  // sent first would be refused and leave only the Hello's sample).
  EXPECT_EQ(c.clock().samples, 9);
  ASSERT_TRUE(c.Subscribe().ok());
  server.reset();
  server = std::make_unique<PoseServer>(&service, so);
  ASSERT_TRUE(server->Start().ok());
  Result<ObjectPose> head = c.GetPose("head");  // dials and authenticates again
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  EXPECT_EQ(c.role(), "read");
  ASSERT_TRUE(WaitUntil([&] { return server->client_count() == 1; }));
  Result<PoseFrame> frame = Status(StatusCode::kDeadlineExceeded, "");
  for (uint64_t seq = 1; seq < 500 && !frame.ok(); ++seq) {  // until the Subscribe is in
    server->Publish(MakeFrame(seq));
    frame = c.NextFrame(10);
  }
  EXPECT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(server->stats().auth_failures, 0u);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace cvbar
