// StreamFixture: a PoseServer on a free loopback port over a FakePoseService,
// and PoseClients subscribed to it. (Shared by pose_server_test.cc,
// pose_stream_test.cc and udp_stream_test.cc.)
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <utility>

#include "client/pose/pose_client.h"
#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar::nettest {

class StreamFixture : public ::testing::Test {
 protected:
  // Starts server_ with `o` on a port the OS picks (o.port is ignored).
  void StartServer(PoseServer::Options o = {}) {
    o.port = 0;
    server_ = std::make_unique<PoseServer>(&service_, o);
    Status s = server_->Start();
    ASSERT_TRUE(s.ok()) << s.ToString();
    ASSERT_GT(server_->port(), 0);
  }
  PoseClient::Options Opts() const {
    return {.host = "127.0.0.1", .port = server_->port(), .client_name = "stream-test"};
  }
  // Connected and subscribed, the Subscribe seen by the server (a query is
  // answered only after the messages before it).
  std::unique_ptr<PoseClient> Subscribed(PoseClient::Options o) {
    auto c = std::make_unique<PoseClient>(std::move(o));
    EXPECT_TRUE(c->Connect().ok());
    EXPECT_TRUE(c->Subscribe().ok());
    EXPECT_TRUE(c->ListObjects().ok());
    return c;
  }
  // Reads frames until one with this seq arrives; false on timeout.
  static bool ReadUntilSeq(PoseClient& c, uint64_t seq, PoseFrame* last = nullptr) {
    for (int i = 0; i < 2000; ++i) {
      Result<PoseFrame> f = c.NextFrame(5000);
      if (!f.ok()) return false;
      if (last) *last = *f;
      if (f->seq >= seq) return f->seq == seq;
    }
    return false;
  }

  FakePoseService service_;
  std::unique_ptr<PoseServer> server_;
};

}  // namespace cvbar::nettest
