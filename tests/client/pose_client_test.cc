#include "client/pose/pose_client.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <functional>
#include <memory>
#include <thread>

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
