// The PoseServer tests' fixture (tests/net/pose_server_test.cc and
// pose_server_limits_test.cc): a server over a FakePoseService on loopback
// (nettest::StreamFixture), a named client, raw protocol messages, and a way
// to keep the io thread busy.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/framing.h"
#include "tests/net/raw_client.h"
#include "tests/net/stream_fixture.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar::nettest {

inline v1::Message SubscribeMsg(const std::string& name) {
  v1::Message m;
  m.mutable_subscribe()->set_client_name(name);
  return m;
}

inline v1::Message ListQuery(uint64_t id) {
  v1::Message m;
  m.mutable_query()->set_request_id(id);
  m.mutable_query()->mutable_list_objects();
  return m;
}

class PoseServerTest : public StreamFixture {
 protected:
  PoseClient::Options ClientOptions() const {
    PoseClient::Options o = Opts();
    o.client_name = "test-client";
    return o;
  }
  // Connects, subscribes and makes sure the server has seen the Subscribe.
  std::unique_ptr<PoseClient> Subscribed() { return StreamFixture::Subscribed(ClientOptions()); }

  // Puts the io thread to sleep for service_.slow_ms: `busy` (just
  // connected) asks for GetPose("slow"); busy.ReadUntil(kReply) returns once
  // the io thread is back.
  void OccupyIoThread(RawClient& busy) {
    ASSERT_TRUE(busy.Read().has_value());  // Hello
    v1::Message q;
    q.mutable_query()->set_request_id(1);
    q.mutable_query()->mutable_get_pose()->set_name("slow");
    const int calls = service_.get_pose_calls.load();
    ASSERT_TRUE(busy.Send(q));
    ASSERT_TRUE(WaitUntil([&] { return service_.get_pose_calls.load() == calls + 1; }));
  }
};

// Every message the server sends until it closes the connection.
inline std::vector<v1::Message> ReadToEnd(RawClient& raw) {
  std::vector<v1::Message> got;
  while (std::optional<v1::Message> m = raw.Read()) got.push_back(*m);
  return got;
}

}  // namespace cvbar::nettest
