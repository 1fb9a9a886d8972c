// The pose service's stream options end to end (PoseServer + PoseClient or a
// raw socket on loopback): clock sync stamps, max_rate_hz (latest wins),
// object filter, by_id with descriptions (the UDP stream:
// udp_stream_test.cc). No assertion depends on how fast the machine is.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "server/base/clock.h"
#include "server/net/pose_server.h"
#include "tests/net/raw_client.h"
#include "tests/net/stream_fixture.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using nettest::MakeFrame;
using nettest::RawClient;
using nettest::StreamFixture;
using nettest::WaitUntil;

class PoseStreamTest : public StreamFixture {
 protected:
  // A raw subscriber, Hello read and the Subscribe seen by the server.
  static bool RawSubscribe(RawClient& raw, const v1::Subscribe& sub) {
    if (!raw.connected() || !raw.Read()) return false;
    v1::Message m;
    *m.mutable_subscribe() = sub;
    v1::Message q;
    q.mutable_query()->set_request_id(1);
    q.mutable_query()->mutable_list_objects();
    return raw.Send(m) && raw.Send(q) && raw.ReadUntil(v1::Message::kReply).has_value();
  }
};

TEST_F(PoseStreamTest, HelloAndClockSyncCarryDaemonTimes) {
  StartServer();
  const int64_t before = MonotonicNowNs();
  RawClient raw(server_->port());
  std::optional<v1::Message> hello = raw.Read();
  ASSERT_TRUE(hello && hello->has_hello());
  EXPECT_TRUE(hello->hello().udp_available());
  EXPECT_GE(hello->hello().server_time_ns(), before);
  EXPECT_LE(hello->hello().server_time_ns(), MonotonicNowNs());

  v1::Message q;
  q.mutable_query()->set_request_id(77);
  q.mutable_query()->mutable_clock_sync()->set_client_send_ns(-123456789);
  const int64_t sent = MonotonicNowNs();
  ASSERT_TRUE(raw.Send(q));
  std::optional<v1::Message> r = raw.ReadUntil(v1::Message::kReply);
  const int64_t got = MonotonicNowNs();
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->reply().request_id(), 77u);
  ASSERT_TRUE(r->reply().has_clock());
  const v1::ClockSyncResult& c = r->reply().clock();
  EXPECT_EQ(c.client_send_ns(), -123456789);  // t0 echoed untouched
  EXPECT_GE(c.server_receive_ns(), sent);     // same host: same clock
  EXPECT_LE(c.server_receive_ns(), c.server_send_ns());
  EXPECT_LE(c.server_send_ns(), got);
}

TEST_F(PoseStreamTest, RateLimitedSubscriberGetsTheNewestFrameAndNeverMore) {
  StartServer();
  PoseClient::Options limited_opts = Opts();
  limited_opts.max_rate_hz = 100;
  auto limited = Subscribed(limited_opts);
  auto full = Subscribed(Opts());
  constexpr uint64_t kFrames = 1000;

  const auto start = std::chrono::steady_clock::now();
  std::thread publisher([&] {  // about 1 kHz
    for (uint64_t seq = 1; seq <= kFrames; ++seq) {
      server_->Publish(MakeFrame(seq));
      std::this_thread::sleep_for(std::chrono::microseconds(1000));
    }
  });
  uint64_t previous = 0;
  PoseFrame last;
  bool done = false;
  while (!done) {
    Result<PoseFrame> f = limited->NextFrame(5000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    EXPECT_GT(f->seq, previous);  // never an older frame after a newer one
    previous = f->seq;
    last = *f;
    done = f->seq == kFrames;
  }
  publisher.join();
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(ReadUntilSeq(*full, kFrames));

  EXPECT_EQ(last.seq, kFrames);  // the last published frame is not lost to the gate
  const PoseClient::StreamStats ls = limited->stream_stats();
  EXPECT_EQ(ls.frames_lost, 0u);  // skipped frames leave no stream_seq gap
  // At most 100 per second over the time frames were sent, plus the first.
  EXPECT_LE(static_cast<double>(ls.frames_received), 100.0 * elapsed_s + 1.0);
  EXPECT_LT(ls.frames_received, kFrames / 2);
  // Every frame either went to the limited client or was replaced there.
  EXPECT_TRUE(WaitUntil([&] {
    return ls.frames_received + server_->stats().frames_rate_limited == kFrames;
  })) << ls.frames_received
      << " + " << server_->stats().frames_rate_limited;
  // The unlimited subscriber got (or saw the gap of) every one.
  const PoseClient::StreamStats fs = full->stream_stats();
  EXPECT_EQ(fs.frames_received + fs.frames_lost, kFrames);
}

TEST_F(PoseStreamTest, ObjectFilterSendsOnlyTheNamedObjects) {
  StartServer();
  PoseClient::Options o = Opts();
  o.objects = {"obj2", "obj0", "not-there"};
  auto c = Subscribed(o);
  const PoseFrame sent = MakeFrame(5, 4);
  server_->Publish(sent);
  Result<PoseFrame> f = c->NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_EQ(f->objects.size(), 2u);
  EXPECT_EQ(f->objects[0].name, "obj0");
  EXPECT_EQ(f->objects[1].name, "obj2");
  EXPECT_EQ(f->objects[1].world_from_object.translation,
            sent.objects[2].world_from_object.translation);
}

TEST_F(PoseStreamTest, ByIdFramesAreSmallerAndResolveToNames) {
  StartServer();
  RawClient plain(server_->port()), by_id(server_->port());
  v1::Subscribe sub;
  ASSERT_TRUE(RawSubscribe(plain, sub));
  sub.set_by_id(true);
  ASSERT_TRUE(RawSubscribe(by_id, sub));
  PoseClient::Options o = Opts();
  o.by_id = true;
  auto client = Subscribed(o);

  const PoseFrame sent = MakeFrame(9, 8);
  server_->Publish(sent);
  std::optional<v1::Message> a = plain.ReadUntil(v1::Message::kPoseFrame);
  std::optional<v1::Message> b = by_id.ReadUntil(v1::Message::kPoseFrame);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(b->pose_frame().objects_size(), 8);
  for (const auto& obj : b->pose_frame().objects()) {
    EXPECT_TRUE(obj.name().empty());
    EXPECT_GE(obj.id(), 1u);
  }
  EXPECT_LT(b->ByteSizeLong(), a->ByteSizeLong());

  Result<PoseFrame> f = client->NextFrame(5000);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_EQ(f->objects.size(), 8u);
  for (size_t i = 0; i < 8; ++i) EXPECT_EQ(f->objects[i].name, sent.objects[i].name);
}

TEST_F(PoseStreamTest, DescriptionsComeOnSubscribeAndAgainWhenTheObjectSetChanges) {
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.connected() && raw.Read());
  v1::Message m;
  m.mutable_subscribe()->set_by_id(true);
  ASSERT_TRUE(raw.Send(m));
  std::optional<v1::Message> d = raw.ReadUntil(v1::Message::kDescriptions);
  ASSERT_TRUE(d.has_value());
  const uint64_t v0 = d->descriptions().version();
  std::map<std::string, v1::ObjectDescription> by_name;
  for (const auto& o : d->descriptions().objects()) by_name[o.name()] = o;
  ASSERT_TRUE(by_name.count("head") && by_name.count("wand"));  // the service's objects
  EXPECT_EQ(by_name["head"].kind(), "head");
  EXPECT_EQ(by_name["head"].dof(), 6);

  // New names: descriptions (version + 1) before the frame that uses them.
  server_->Publish(MakeFrame(1, 3));
  std::optional<v1::Message> next = raw.Read();
  ASSERT_TRUE(next && next->has_descriptions());
  EXPECT_EQ(next->descriptions().version(), v0 + 1);
  EXPECT_EQ(next->descriptions().objects_size(), 5);
  next = raw.Read();
  ASSERT_TRUE(next && next->has_pose_frame());
  // The same set again: no descriptions.
  server_->Publish(MakeFrame(2, 3));
  next = raw.Read();
  ASSERT_TRUE(next && next->has_pose_frame());
  EXPECT_EQ(next->pose_frame().seq(), 2u);
  // One more object: version + 1 again; ids of the old ones unchanged.
  server_->Publish(MakeFrame(3, 4));
  next = raw.Read();
  ASSERT_TRUE(next && next->has_descriptions());
  EXPECT_EQ(next->descriptions().version(), v0 + 2);
  for (const auto& o : next->descriptions().objects()) {
    if (by_name.count(o.name())) {
      EXPECT_EQ(o.id(), by_name[o.name()].id());
    }
  }
}

// The UDP stream and its loss accounting: tests/net/udp_stream_test.cc.

TEST_F(PoseStreamTest, BadSubscribeOptionIsAnErrorNamingTheField) {
  StartServer();
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.connected() && raw.Read());
  v1::Message m;
  m.mutable_subscribe()->set_max_rate_hz(-5);
  ASSERT_TRUE(raw.Send(m));
  std::optional<v1::Message> e = raw.ReadUntil(v1::Message::kError);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->error().code(), v1::ERROR_CODE_INVALID_ARGUMENT);
  EXPECT_NE(e->error().message().find("subscribe.max_rate_hz"), std::string::npos)
      << e->error().message();
}

}  // namespace
}  // namespace cvbar
