// PoseServer: the handshake, the stream, queries, many clients, bad clients,
// options, world snapshots, stop and restart.
#include "server/net/pose_server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <thread>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/log.h"
#include "tests/net/pose_server_fixture.h"
#include "tests/net/raw_client.h"
#include "tests/net/stream_fixture.h"
#include "tests/proto/expect_same_frame.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using namespace nettest;  // the fixtures and helpers of tests/net

TEST_F(PoseServerTest, HelloCarriesServerNameAndCanvas) {
  StartServer();
  PoseClient c(ClientOptions());
  Status s = c.Connect();
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c.connected());
  EXPECT_EQ(c.server_info().server_name, "fake-trackd");
  EXPECT_EQ(c.server_info().protocol_version, 1u);
  EXPECT_DOUBLE_EQ(c.server_info().canvas_width_m, 2.4);
  EXPECT_DOUBLE_EQ(c.server_info().canvas_height_m, 1.8);
  EXPECT_EQ(c.server_info().capabilities,
            (std::vector<std::string>{"pose-stream", "get-pose", "teach"}));
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
}

TEST_F(PoseServerTest, SubscriberReceivesPublishedFramesInOrderWithFieldsIntact) {
  StartServer();
  auto c = Subscribed();
  for (uint64_t seq = 1; seq <= 20; ++seq) {
    const PoseFrame f = MakeFrame(seq, 4);
    server_->Publish(f);
    Result<PoseFrame> got = c->NextFrame(5000);
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSameFrame(f, *got);
  }
}

TEST_F(PoseServerTest, BurstArrivesCompleteAndInOrder) {
  StartServer({.max_queued_frames = 64});
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.connected());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  ASSERT_TRUE(raw.Send(SubscribeMsg("raw")));
  ASSERT_TRUE(raw.Send(ListQuery(1)));
  ASSERT_TRUE(raw.ReadUntil(v1::Message::kReply).has_value());
  for (uint64_t seq = 1; seq <= 50; ++seq) server_->Publish(MakeFrame(seq));
  for (uint64_t seq = 1; seq <= 50; ++seq) {
    std::optional<v1::Message> m = raw.ReadUntil(v1::Message::kPoseFrame);
    ASSERT_TRUE(m.has_value()) << seq;
    EXPECT_EQ(m->pose_frame().seq(), seq);
  }
  EXPECT_EQ(server_->frames_dropped(), 0u);
}

TEST_F(PoseServerTest, UnsubscribedClientGetsNoFrames) {
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  server_->Publish(MakeFrame(1));
  ASSERT_TRUE(raw.Send(ListQuery(9)));
  std::optional<v1::Message> m = raw.Read();
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->body_case(), v1::Message::kReply);  // no PoseFrame before it
  EXPECT_EQ(m->reply().request_id(), 9u);
}

TEST_F(PoseServerTest, QueriesRoundTrip) {
  StartServer();
  PoseClient c(ClientOptions());
  ASSERT_TRUE(c.Connect().ok());

  Result<ObjectPose> head = c.GetPose("head");
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  const ObjectPose want = service_.GetPose("head", std::nullopt).value();
  EXPECT_EQ(head->name, "head");
  EXPECT_EQ(head->dof, 6);
  EXPECT_TRUE(head->tracked);
  EXPECT_EQ(head->world_from_object.translation, want.world_from_object.translation);
  EXPECT_TRUE(head->world_from_object.rotation.isApprox(want.world_from_object.rotation, 1e-15));

  // at_ns reaches the service: extrapolated by velocity * 2 s.
  Result<ObjectPose> later = c.GetPose("head", nettest::kRefNs + 2'000'000'000);
  ASSERT_TRUE(later.ok());
  EXPECT_LT((later->world_from_object.translation -
             (want.world_from_object.translation + 2.0 * want.velocity_in_world))
                .norm(),
            1e-12);

  Result<std::vector<ObjectInfo>> list = c.ListObjects();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].name, "head");
  EXPECT_EQ((*list)[0].kind, "head");
  EXPECT_EQ((*list)[0].dof, 6);
  EXPECT_EQ((*list)[1].name, "wand");
  EXPECT_EQ((*list)[1].kind, "point");

  // The service's typed figures, flattened once at the wire, with the
  // server's own counters filled in.
  Result<Stats> stats = c.GetStats();
  ASSERT_TRUE(stats.ok());
  DaemonStats want_stats = service_.GetStats();
  want_stats.server.clients = 1;
  EXPECT_EQ(stats->values, FlattenStats(want_stats));
  EXPECT_EQ(stats->values.at("tracker.rate_hz"), 59.94);
  EXPECT_EQ(stats->values.at("camera.1.dropped"), 3);
  EXPECT_EQ(stats->values.at("object.wand.tracked"), 0);
  EXPECT_EQ(stats->values.at("server.clients"), 1);

  Result<WorldSnapshot> world = c.GetWorld();
  ASSERT_TRUE(world.ok());
  EXPECT_EQ(world->version, 3u);
  ASSERT_EQ(world->nodes.size(), 2u);
  EXPECT_EQ(world->nodes[1].name, "skull");
  EXPECT_EQ(world->nodes[1].parent, "head_node");
  EXPECT_EQ(world->nodes[1].mesh, "ch2.nii.gz");
  EXPECT_EQ(world->nodes[1].parent_from_node.translation, Eigen::Vector3d(0, -0.1, -0.05));

  Result<TeachResult> taught =
      c.Teach({.camera = 1, .x = 10, .y = 20, .width = 30, .height = 40, .marker = "red"});
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  EXPECT_EQ(taught->marker, "red");
  EXPECT_EQ(taught->hue_min, 10);
  EXPECT_EQ(taught->hue_max, 40);
  EXPECT_EQ(taught->sat_min, 20);
  EXPECT_EQ(taught->val_min, 40);
}

TEST_F(PoseServerTest, FailedQueryIsAnErrorReplyNotADisconnect) {
  StartServer();
  PoseClient c(ClientOptions());
  ASSERT_TRUE(c.Connect().ok());
  Result<ObjectPose> missing = c.GetPose("foo");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message(), "no object named 'foo'");
  Result<TeachResult> bad = c.Teach({.camera = 5, .marker = "red"});
  EXPECT_EQ(bad.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(bad.status().message(), "camera 5: the rig has 2 cameras");
  // A throwing service becomes INTERNAL, and the server survives it.
  Result<ObjectPose> threw = c.GetPose("throw");
  EXPECT_EQ(threw.status().code(), StatusCode::kInternal);
  EXPECT_NE(threw.status().message().find("synthetic failure"), std::string::npos);
  EXPECT_TRUE(c.connected());
  EXPECT_TRUE(c.GetPose("head").ok());
  EXPECT_EQ(server_->client_count(), 1u);
}

TEST_F(PoseServerTest, RepliesCarryTheRequestId) {
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  std::string batch;  // three queries in one write, ids out of order
  for (uint64_t id : {17u, 3u, 99u}) ASSERT_TRUE(AppendFrame(ListQuery(id), &batch).ok());
  ASSERT_TRUE(raw.Send(batch));
  for (uint64_t id : {17u, 3u, 99u}) {
    std::optional<v1::Message> m = raw.ReadUntil(v1::Message::kReply);
    ASSERT_TRUE(m.has_value());
    EXPECT_EQ(m->reply().request_id(), id);
    EXPECT_EQ(m->reply().result_case(), v1::Reply::kObjects);
  }
}

TEST_F(PoseServerTest, UnknownQueryKindIsUnimplementedAndUnknownBodiesAreIgnored) {
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  ASSERT_TRUE(raw.Send(std::string(1, '\0')));  // an empty Message (body from a newer peer)
  v1::Message q;
  q.mutable_query()->set_request_id(5);  // no kind
  ASSERT_TRUE(raw.Send(q));
  std::optional<v1::Message> m = raw.Read();
  ASSERT_TRUE(m.has_value());
  ASSERT_EQ(m->body_case(), v1::Message::kReply);
  EXPECT_EQ(m->reply().request_id(), 5u);
  EXPECT_EQ(m->reply().error().code(), v1::ERROR_CODE_UNIMPLEMENTED);
  ASSERT_TRUE(raw.Send(ListQuery(6)));
  m = raw.Read();
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->reply().request_id(), 6u);
}

TEST_F(PoseServerTest, SixteenPlusClientsAllReceiveFrames) {
  StartServer();
  constexpr int kClients = 20;
  std::vector<std::unique_ptr<PoseClient>> clients;
  for (int i = 0; i < kClients; ++i) clients.push_back(Subscribed());
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == kClients; }));
  for (uint64_t seq = 1; seq <= 5; ++seq) {
    const PoseFrame f = MakeFrame(seq, 8);
    server_->Publish(f);
    for (auto& c : clients) {
      Result<PoseFrame> got = c->NextFrame(5000);
      ASSERT_TRUE(got.ok()) << got.status().ToString();
      ExpectSameFrame(f, *got);
    }
  }
}

// Sends random bytes until the server hangs up; the server must answer with
// one Error and close, and a well-behaved client must not notice.
TEST_F(PoseServerTest, GarbageClientIsDroppedOthersUnaffected) {
  StartServer({.max_frame_bytes = 4096});
  auto good = Subscribed();
  std::mt19937 rng(static_cast<unsigned>(std::rand()));
  for (int round = 0; round < 3; ++round) {
    RawClient raw(server_->port());
    ASSERT_TRUE(raw.connected());
    std::optional<v1::Message> hello = raw.Read();
    ASSERT_TRUE(hello.has_value());
    ASSERT_EQ(hello->body_case(), v1::Message::kHello);
    ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 2; }));
    // 64 KiB of noise: more than one maximal frame, so the stream must break.
    std::string noise(64 * 1024, '\0');
    for (char& ch : noise) ch = static_cast<char>(rng());
    raw.Send(noise);  // may fail part-way once the server stops reading
    raw.ShutdownWrite();
    std::optional<v1::Message> err = raw.ReadUntil(v1::Message::kError);
    ASSERT_TRUE(err.has_value()) << "no Error before the server closed";
    EXPECT_TRUE(err->error().code() == v1::ERROR_CODE_INVALID_ARGUMENT ||
                err->error().code() == v1::ERROR_CODE_RESOURCE_EXHAUSTED)
        << err->ShortDebugString();
    EXPECT_FALSE(raw.Read().has_value());
    EXPECT_TRUE(raw.eof());
    EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
    EXPECT_EQ(server_->stats().sessions_rejected, static_cast<uint64_t>(round + 1));

    const PoseFrame f = MakeFrame(100 + round);
    server_->Publish(f);
    Result<PoseFrame> got = good->NextFrame(5000);
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    EXPECT_EQ(got->seq, f.seq);
    EXPECT_TRUE(good->GetPose("head").ok());
  }
}

TEST_F(PoseServerTest, OversizeLengthGetsResourceExhaustedAndDisconnect) {
  StartServer();
  auto good = Subscribed();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  std::string header;
  AppendVarint(2u << 20, &header);  // 2 MiB, the limit is 1 MiB
  ASSERT_TRUE(raw.Send(header + "abc"));
  std::optional<v1::Message> err = raw.ReadUntil(v1::Message::kError);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(err->error().code(), v1::ERROR_CODE_RESOURCE_EXHAUSTED);
  EXPECT_NE(err->error().message().find(std::to_string(2u << 20)), std::string::npos)
      << err->error().message();
  EXPECT_NE(err->error().message().find(std::to_string(1u << 20)), std::string::npos);
  EXPECT_FALSE(raw.Read().has_value());
  EXPECT_TRUE(raw.eof());  // closed by the server (after a linger at most)
  server_->Publish(MakeFrame(7));
  Result<PoseFrame> got = good->NextFrame(5000);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->seq, 7u);
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
}

TEST_F(PoseServerTest, SlowClientLosesOldestFramesAndNeverBlocksPublish) {
  // A long write deadline: this slow client stalls while the fast one drains,
  // and must lose frames, not its connection.
  StartServer({.max_queued_frames = 4, .write_timeout_ms = 120'000});
  auto fast = Subscribed();
  RawClient slow(server_->port(), /*rcvbuf=*/4096);
  ASSERT_TRUE(slow.Read().has_value());
  ASSERT_TRUE(slow.Send(SubscribeMsg("slow")));
  ASSERT_TRUE(slow.Send(ListQuery(1)));
  ASSERT_TRUE(slow.ReadUntil(v1::Message::kReply).has_value());
  // ~10 KB frames, 2000 of them: far more than the socket buffers hold, so the
  // server must drop for `slow` (which reads nothing meanwhile).
  constexpr uint64_t kFrames = 2000;
  for (uint64_t seq = 1; seq <= kFrames; ++seq) server_->Publish(MakeFrame(seq, 128));
  ASSERT_TRUE(WaitUntil([&] { return server_->frames_dropped() > 0; }));
  // The fast client gets to the newest frame.
  uint64_t last = 0;
  while (last < kFrames) {
    Result<PoseFrame> f = fast->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_GT(f->seq, last);
    last = f->seq;
  }
  // The slow one sees increasing seqs with gaps, ending with the newest.
  uint64_t prev = 0, received = 0;
  while (prev < kFrames) {
    std::optional<v1::Message> m = slow.ReadUntil(v1::Message::kPoseFrame);
    ASSERT_TRUE(m.has_value()) << "after seq " << prev;
    EXPECT_GT(m->pose_frame().seq(), prev);
    prev = m->pose_frame().seq();
    ++received;
  }
  EXPECT_LT(received, kFrames);
  EXPECT_EQ(server_->client_count(), 2u);
}

TEST_F(PoseServerTest, PortInUseGivesAClearError) {
  StartServer();
  PoseServer second(&service_, {.port = server_->port()});
  Status s = second.Start();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.message(),
            "127.0.0.1:" + std::to_string(server_->port()) + ": address already in use");
  EXPECT_FALSE(second.running());
}

TEST_F(PoseServerTest, OptionsCheckNamesTheField) {
  PoseServer::Options o;
  o.port = 70000;
  EXPECT_NE(o.Check().message().find("pose_server.port"), std::string::npos);
  o = {};
  o.max_queued_frames = 0;
  EXPECT_NE(o.Check().message().find("pose_server.max_queued_frames"), std::string::npos);
  o = {};
  o.hello_timeout_ms = 0;
  EXPECT_NE(o.Check().message().find("pose_server.hello_timeout_ms"), std::string::npos);
  o = {};
  o.write_timeout_ms = -5;
  EXPECT_NE(o.Check().message().find("pose_server.write_timeout_ms"), std::string::npos);
  o = {};
  o.idle_timeout_ms = -1;
  EXPECT_NE(o.Check().message().find("pose_server.idle_timeout_ms"), std::string::npos);
  o = {};
  o.keepalive_count = 0;
  EXPECT_NE(o.Check().message().find("pose_server.keepalive_count"), std::string::npos);
  o.keepalive_idle_s = 0;  // keepalive off: the other keepalive fields do not matter
  EXPECT_TRUE(o.Check().ok());
  o = {};
  o.bind_address = "not-an-address";
  o.port = 0;
  PoseServer s(&service_, o);
  Status st = s.Start();
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("pose_server.bind_address"), std::string::npos);
  EXPECT_TRUE(PoseServer::Options{}.Check().ok());
}

TEST_F(PoseServerTest, ClientsBeyondMaxClientsAreRejected) {
  StartServer({.max_clients = 2});
  PoseClient a(ClientOptions()), b(ClientOptions()), c(ClientOptions());
  ASSERT_TRUE(a.Connect().ok());
  ASSERT_TRUE(b.Connect().ok());
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s.ToString();
  EXPECT_NE(s.message().find("server is full"), std::string::npos) << s.message();
  EXPECT_EQ(server_->client_count(), 2u);
  EXPECT_EQ(server_->stats().sessions_rejected, 1u);
  EXPECT_EQ(server_->stats().sessions_timed_out, 0u);
  a.Close();
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
  EXPECT_TRUE(c.Connect().ok());
}

TEST_F(PoseServerTest, PublishWorldReachesSubscribersAndLateSubscribers) {
  StartServer();
  auto early = Subscribed();
  WorldSnapshot w = service_.GetWorld();
  w.version = 11;
  server_->PublishWorld(w);
  ASSERT_TRUE(WaitUntil([&] {
    (void)early->GetStats();  // any call reads what arrived
    return early->latest_world().has_value();
  }));
  EXPECT_EQ(early->latest_world()->version, 11u);
  EXPECT_EQ(early->latest_world()->nodes.size(), 2u);
  auto late = Subscribed();  // gets the kept snapshot on Subscribe
  ASSERT_TRUE(late->latest_world().has_value());
  EXPECT_EQ(late->latest_world()->version, 11u);
}

TEST_F(PoseServerTest, StopDisconnectsClientsAndCanRestart) {
  StartServer();
  auto c = Subscribed();
  const int port = server_->port();
  server_->Stop();
  EXPECT_FALSE(server_->running());
  EXPECT_EQ(server_->client_count(), 0u);
  server_->Publish(MakeFrame(1));  // no-op, no crash
  Result<ObjectPose> r = c->GetPose("head");
  EXPECT_EQ(r.status().code(), StatusCode::kUnavailable) << r.status().ToString();
  // Same object, same port again (SO_REUSEADDR despite TIME_WAIT).
  PoseServer again(&service_, {.port = port});
  Status s = again.Start();
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(c->Reconnect().ok());
  EXPECT_TRUE(c->GetPose("head").ok());
}

}  // namespace
}  // namespace cvbar
