// PoseServer under time and size limits: the hello, idle and write deadlines,
// TCP keepalive, deferred teach answers, bounded filters and queues, and
// escaped, rate-limited log lines for what peers send.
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
#include "server/net/pose_server.h"
#include "tests/net/pose_server_fixture.h"
#include "tests/net/raw_client.h"
#include "tests/net/stream_fixture.h"
#include "tests/proto/expect_same_frame.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using namespace nettest;  // the fixtures and helpers of tests/net

// 64 peers that connect and never send would fill every slot for good. The
// hello deadline closes them (each gets Hello, then one DEADLINE_EXCEEDED
// Error), and a real client then gets in and receives frames.
TEST_F(PoseServerTest, SilentPeersAreClosedAfterTheHelloTimeout) {
  StartServer({.max_clients = 64, .linger_ms = 100, .hello_timeout_ms = 200});
  std::vector<std::unique_ptr<RawClient>> silent;
  for (int i = 0; i < 64; ++i) {
    silent.push_back(std::make_unique<RawClient>(server_->port()));
    ASSERT_TRUE(silent.back()->connected()) << i;
  }
  ASSERT_TRUE(WaitUntil([&] { return server_->stats().sessions_timed_out == 64; }, 20000))
      << server_->stats().sessions_timed_out;
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 0; }));
  for (auto& peer : silent) {
    const std::vector<v1::Message> got = ReadToEnd(*peer);
    ASSERT_EQ(got.size(), 2u);
    EXPECT_EQ(got[0].body_case(), v1::Message::kHello);
    ASSERT_EQ(got[1].body_case(), v1::Message::kError);
    EXPECT_EQ(got[1].error().code(), v1::ERROR_CODE_DEADLINE_EXCEEDED);
    EXPECT_NE(got[1].error().message().find("hello_timeout_ms"), std::string::npos)
        << got[1].error().message();
    EXPECT_TRUE(peer->eof());
  }
  auto good = Subscribed();
  server_->Publish(MakeFrame(5));
  Result<PoseFrame> f = good->NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 5u);
  EXPECT_EQ(server_->stats().sessions_rejected, 0u);
  EXPECT_EQ(server_->stats().clients, 1u);
}

// A client whose first message arrives in time stays, even when it then
// only listens (no idle limit by default).
TEST_F(PoseServerTest, APureSubscriberOutlivesTheHelloTimeout) {
  StartServer({.hello_timeout_ms = 200});
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Send(SubscribeMsg("listener")));  // at once, before reading the Hello
  ASSERT_TRUE(raw.Send(ListQuery(1)));
  ASSERT_TRUE(raw.ReadUntil(v1::Message::kReply).has_value());
  // Frames until well past the hello deadline, measured by the server's
  // own timer: a second, silent peer must time out first.
  RawClient silent(server_->port());
  ASSERT_TRUE(WaitUntil([&] { return server_->stats().sessions_timed_out == 1; }));
  for (uint64_t seq = 1; seq <= 3; ++seq) {
    server_->Publish(MakeFrame(seq));
    std::optional<v1::Message> m = raw.ReadUntil(v1::Message::kPoseFrame);
    ASSERT_TRUE(m.has_value());
    EXPECT_EQ(m->pose_frame().seq(), seq);
  }
  EXPECT_EQ(server_->stats().sessions_timed_out, 1u);
  EXPECT_EQ(server_->client_count(), 1u);
}

// A subscriber that stops reading (tiny receive buffer, so the kernel
// buffers fill quickly) is closed by the write deadline; a good client
// keeps receiving throughout and afterwards.
TEST_F(PoseServerTest, StalledReaderIsClosedByTheWriteDeadline) {
  StartServer({.max_queued_frames = 4, .send_buffer_bytes = 4096, .write_timeout_ms = 200});
  auto good = Subscribed();
  RawClient stalled(server_->port(), /*rcvbuf=*/4096);
  ASSERT_TRUE(stalled.Read().has_value());  // Hello
  ASSERT_TRUE(stalled.Send(SubscribeMsg("stalled")));
  ASSERT_TRUE(stalled.Send(ListQuery(1)));
  ASSERT_TRUE(stalled.ReadUntil(v1::Message::kReply).has_value());
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 2; }));
  // ~10 KB frames: a few fill the stalled peer's buffers. The good client
  // reads every frame before the next is published.
  uint64_t seq = 0;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (server_->stats().sessions_timed_out == 0 && std::chrono::steady_clock::now() < give_up) {
    server_->Publish(MakeFrame(++seq, 128));
    Result<PoseFrame> f = good->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    ASSERT_EQ(f->seq, seq);
  }
  ASSERT_EQ(server_->stats().sessions_timed_out, 1u);
  EXPECT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
  // What the kernel had taken is delivered, then the stream ends.
  ReadToEnd(stalled);
  EXPECT_TRUE(stalled.eof());
  for (int i = 0; i < 3; ++i) {
    server_->Publish(MakeFrame(++seq, 128));
    Result<PoseFrame> f = good->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_EQ(f->seq, seq);
  }
  EXPECT_EQ(server_->stats().sessions_rejected, 0u);
}

TEST_F(PoseServerTest, IdleTimeoutClosesAClientThatFallsSilent) {
  StartServer({.linger_ms = 100, .idle_timeout_ms = 200});
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  ASSERT_TRUE(raw.Send(ListQuery(4)));
  std::optional<v1::Message> reply = raw.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(reply->reply().request_id(), 4u);
  const std::vector<v1::Message> rest = ReadToEnd(raw);  // silent from here on
  ASSERT_EQ(rest.size(), 1u);
  ASSERT_EQ(rest[0].body_case(), v1::Message::kError);
  EXPECT_EQ(rest[0].error().code(), v1::ERROR_CODE_DEADLINE_EXCEEDED);
  EXPECT_NE(rest[0].error().message().find("idle_timeout_ms"), std::string::npos);
  EXPECT_TRUE(raw.eof());
  EXPECT_EQ(server_->stats().sessions_timed_out, 1u);
}

// The server's end of the connection to `client`: this test shares the
// process with the server, so the accepted socket is one of our descriptors
// (local port = the server's, peer port = the client's).
int ServerSideFd(int server_port, int client_port) {
  for (int fd = 0; fd < 4096; ++fd) {
    sockaddr_in local{}, peer{};
    socklen_t n = sizeof local, m = sizeof peer;
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &n) != 0) continue;
    if (local.sin_family != AF_INET || ntohs(local.sin_port) != server_port) continue;
    if (::getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &m) != 0) continue;
    if (ntohs(peer.sin_port) == client_port) return fd;
  }
  return -1;
}

int IntSockOpt(int fd, int level, int name) {
  int v = -1;
  socklen_t n = sizeof v;
  return ::getsockopt(fd, level, name, &v, &n) == 0 ? v : -1;
}

TEST_F(PoseServerTest, AcceptedSocketsHaveTcpKeepalive) {
  StartServer({.keepalive_idle_s = 7, .keepalive_interval_s = 3, .keepalive_count = 4});
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello: accepted and configured
  const int fd = ServerSideFd(server_->port(), raw.local_port());
  ASSERT_GE(fd, 0);
  ASSERT_NE(fd, raw.fd());
  EXPECT_EQ(IntSockOpt(fd, SOL_SOCKET, SO_KEEPALIVE), 1);
  EXPECT_EQ(IntSockOpt(fd, IPPROTO_TCP, TCP_KEEPIDLE), 7);
  EXPECT_EQ(IntSockOpt(fd, IPPROTO_TCP, TCP_KEEPINTVL), 3);
  EXPECT_EQ(IntSockOpt(fd, IPPROTO_TCP, TCP_KEEPCNT), 4);
  EXPECT_EQ(IntSockOpt(raw.fd(), SOL_SOCKET, SO_KEEPALIVE), 0);  // the probe tells them apart
}

v1::Message TeachQuery(uint64_t id, int camera, const std::string& marker) {
  v1::Message m;
  m.mutable_query()->set_request_id(id);
  ToProto(
      TeachRequest{.camera = camera, .x = 10, .y = 20, .width = 30, .height = 40, .marker = marker},
      m.mutable_query()->mutable_teach());
  return m;
}

// While a Teach is being computed, the io thread serves everyone (and this
// client's later queries); the answer, given from another thread, arrives
// with its request id.
TEST_F(PoseServerTest, TeachIsAnsweredLaterWithoutBlockingOtherClients) {
  service_.defer_teach = true;
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  ASSERT_TRUE(raw.Send(TeachQuery(21, 1, "red")));
  ASSERT_TRUE(raw.Send(ListQuery(22)));
  std::optional<v1::Message> m = raw.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->reply().request_id(), 22u);  // not held up behind the Teach
  PoseClient other(ClientOptions());
  ASSERT_TRUE(other.Connect().ok());
  EXPECT_TRUE(other.GetPose("head").ok());
  ASSERT_TRUE(WaitUntil([&] { return service_.pending_teaches() == 1; }));
  std::thread answer([&] { service_.FinishTeaches(); });
  answer.join();
  m = raw.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->reply().request_id(), 21u);
  ASSERT_EQ(m->reply().result_case(), v1::Reply::kTeach) << m->ShortDebugString();
  EXPECT_EQ(m->reply().teach().hue_max(), 40);
}

TEST_F(PoseServerTest, TeachFailuresAndThrowsBecomeErrorReplies) {
  service_.defer_teach = true;
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  ASSERT_TRUE(raw.Send(TeachQuery(1, 9, "red")));  // OUT_OF_RANGE, later
  ASSERT_TRUE(raw.Send(TeachQuery(2, 0, "throw")));
  std::optional<v1::Message> m = raw.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->reply().request_id(), 2u);
  EXPECT_EQ(m->reply().error().code(), v1::ERROR_CODE_INTERNAL);
  EXPECT_NE(m->reply().error().message().find("synthetic teach failure"), std::string::npos);
  ASSERT_TRUE(WaitUntil([&] { return service_.pending_teaches() == 1; }));
  service_.FinishTeaches();
  m = raw.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->reply().request_id(), 1u);
  EXPECT_EQ(m->reply().error().code(), v1::ERROR_CODE_OUT_OF_RANGE);
}

// Answers for a client that left, or for a server that is gone, are dropped.
TEST_F(PoseServerTest, TeachAnswerForAGoneClientOrServerIsDropped) {
  service_.defer_teach = true;
  StartServer();
  {
    RawClient leaver(server_->port());
    ASSERT_TRUE(leaver.Read().has_value());
    ASSERT_TRUE(leaver.Send(TeachQuery(1, 0, "red")));
    ASSERT_TRUE(WaitUntil([&] { return service_.pending_teaches() == 1; }));
  }  // closes
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 0; }));
  service_.FinishTeaches();
  auto c = Subscribed();
  EXPECT_TRUE(c->GetPose("head").ok());  // the server carries on

  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  ASSERT_TRUE(raw.Send(TeachQuery(2, 0, "red")));
  ASSERT_TRUE(WaitUntil([&] { return service_.pending_teaches() == 1; }));
  server_.reset();           // stopped and freed with the answer outstanding
  service_.FinishTeaches();  // must not touch the freed server
  EXPECT_EQ(service_.pending_teaches(), 0u);
  const std::vector<v1::Message> rest = ReadToEnd(raw);
  for (const v1::Message& msg : rest) EXPECT_NE(msg.body_case(), v1::Message::kReply);
  EXPECT_TRUE(raw.eof());
}

// ---- hostile clients (issue 16 items 1, 2, 9) ----

// Item 1: a Subscribe listing 200,000 names with max_rate_hz 1e-6 used to
// cost every published frame a 1 MB filter key per subscriber. It is now
// refused, naming the limit, and the others stream on.
TEST_F(PoseServerTest, OversizedObjectFilterIsRefusedNamingTheLimit) {
  StartServer();
  auto good = Subscribed();
  RawClient hostile(server_->port());
  v1::Message m;
  v1::Subscribe* sub = m.mutable_subscribe();
  sub->set_max_rate_hz(1e-6);
  const char digits[] = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";
  for (int i = 0; i < 200'000; ++i)
    sub->add_objects(std::string{digits[i % 62], digits[i / 62 % 62], digits[i / 3844 % 62]});
  ASSERT_LT(m.ByteSizeLong(), size_t{1} << 20);  // fits a frame: only the limit refuses it
  ASSERT_TRUE(hostile.Send(m));
  std::optional<v1::Message> err = hostile.ReadUntil(v1::Message::kError);
  ASSERT_TRUE(err.has_value());
  EXPECT_EQ(err->error().code(), v1::ERROR_CODE_INVALID_ARGUMENT);
  EXPECT_EQ(err->error().message(), "subscribe.objects: 200000 names, at most 256");
  server_->Publish(MakeFrame(9));
  Result<PoseFrame> f = good->NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->seq, 9u);
}

// Item 1: frames published while the io thread is busy (here: a slow query)
// wait in a bounded queue, newest kept, instead of piling up in the
// io_context without limit.
TEST_F(PoseServerTest, FramesPublishedWhileTheIoThreadIsBusyAreBoundedLatestWins) {
  service_.slow_ms = 2000;
  StartServer();
  auto sub = Subscribed();
  RawClient busy(server_->port());
  ASSERT_NO_FATAL_FAILURE(OccupyIoThread(busy));
  constexpr uint64_t kFrames = 1000;
  for (uint64_t seq = 1; seq <= kFrames; ++seq) server_->Publish(MakeFrame(seq, 2));
  ASSERT_TRUE(busy.ReadUntil(v1::Message::kReply).has_value());  // the io thread is back
  Result<PoseFrame> first = sub->NextFrame(5000);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  // The queue keeps max(64, max_queued_frames) frames: the rest were dropped.
  EXPECT_GT(first->seq, kFrames - 100) << "the oldest frames should have been dropped";
  EXPECT_GE(server_->stats().publish_dropped, kFrames - 100);
  uint64_t last = first->seq;
  while (last < kFrames) {  // the rest arrive in order, up to the newest
    Result<PoseFrame> f = sub->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_GT(f->seq, last);
    last = f->seq;
  }
}

// World snapshots published while the io thread is busy wait one at a time:
// each replaces the one before, so the subscriber gets only the newest, and
// nothing piles up in the io_context.
TEST_F(PoseServerTest, WorldsPublishedWhileTheIoThreadIsBusyAreBoundedLatestWins) {
  service_.slow_ms = 2000;
  StartServer();
  RawClient sub(server_->port());
  ASSERT_TRUE(sub.Read().has_value());  // Hello
  ASSERT_TRUE(sub.Send(SubscribeMsg("world-watcher")) && sub.Send(ListQuery(1)));
  ASSERT_TRUE(sub.ReadUntil(v1::Message::kReply).has_value());  // subscribed
  RawClient busy(server_->port());
  ASSERT_NO_FATAL_FAILURE(OccupyIoThread(busy));
  constexpr uint64_t kWorlds = 1000;
  WorldSnapshot w = service_.GetWorld();
  for (uint64_t v = 1; v <= kWorlds; ++v) {
    w.version = v;
    server_->PublishWorld(w);
  }
  ASSERT_TRUE(busy.ReadUntil(v1::Message::kReply).has_value());  // the io thread is back
  EXPECT_EQ(server_->stats().world_dropped, kWorlds - 1);
  // A query sent now is answered after whatever the io thread queued for
  // this client before it: exactly one snapshot, the newest.
  ASSERT_TRUE(sub.Send(ListQuery(2)));
  std::vector<uint64_t> versions;
  for (;;) {
    std::optional<v1::Message> m = sub.Read();
    ASSERT_TRUE(m.has_value());
    if (m->has_world()) versions.push_back(m->world().version());
    if (m->has_reply() && m->reply().request_id() == 2) break;
  }
  EXPECT_EQ(versions, std::vector<uint64_t>{kWorlds});
  // And it is the one kept for later subscribers.
  auto late = Subscribed();
  ASSERT_TRUE(late->latest_world().has_value());
  EXPECT_EQ(late->latest_world()->version, kWorlds);
}

// Item 2: only a valid Subscribe or query clears the hello deadline; an
// empty frame (one 0x00 byte) or a body the server does not take does not.
TEST_F(PoseServerTest, EmptyFrameOrUnknownBodyDoesNotClearTheHelloDeadline) {
  StartServer({.linger_ms = 100, .hello_timeout_ms = 200});
  RawClient empty(server_->port());
  ASSERT_TRUE(empty.Send(std::string_view("\0", 1)));
  RawClient unknown(server_->port());
  v1::Message hello;  // a server-to-client body: ignored, and not a first message
  hello.mutable_hello()->set_protocol_version(1);
  ASSERT_TRUE(unknown.Send(hello));
  for (RawClient* c : {&empty, &unknown}) {
    std::optional<v1::Message> err = c->ReadUntil(v1::Message::kError);
    ASSERT_TRUE(err.has_value());
    EXPECT_EQ(err->error().code(), v1::ERROR_CODE_DEADLINE_EXCEEDED);
  }
  EXPECT_EQ(server_->stats().sessions_timed_out, 2u);
}

// Item 9: a newline in client_name cannot forge log lines, and 200
// Subscribes on one connection do not log 200 lines.
TEST_F(PoseServerTest, PeerSuppliedNamesAreEscapedAndPerPeerLinesAreLimited) {
  std::mutex mu;
  std::vector<std::string> lines;
  SetLogSinkForTest([&](LogLevel, const std::string& module, const std::string& message) {
    std::lock_guard<std::mutex> lock(mu);
    if (module == "net") lines.push_back(message);
  });
  StartServer();
  RawClient raw(server_->port());
  std::string burst;
  for (int i = 0; i < 200; ++i)
    burst += *EncodeFrame(SubscribeMsg("evil\n[0.000 info net] client 10.0.0.9 authenticated"));
  burst += *EncodeFrame(ListQuery(1));
  ASSERT_TRUE(raw.Send(burst));
  ASSERT_TRUE(raw.ReadUntil(v1::Message::kReply).has_value());
  server_.reset();
  SetLogSinkForTest(nullptr);
  int subscribed = 0;
  for (const std::string& line : lines) {
    EXPECT_EQ(line.find('\n'), std::string::npos) << line;
    if (line.find("subscribed") != std::string::npos) {
      ++subscribed;
      EXPECT_NE(line.find("('evil\\x0a[0.000 info net] client"), std::string::npos) << line;
    }
  }
  EXPECT_GE(subscribed, 1);
  EXPECT_LE(subscribed, 25);  // the per-peer burst, not one line per Subscribe
}

}  // namespace
}  // namespace cvbar
