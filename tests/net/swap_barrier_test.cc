// The pose service's swap barrier (server/net/swap_barrier.h): members of a
// lock group released together, the deadline, late and newer reports,
// disconnects, hostile fields and the bounds, through PoseClient::SwapBarrier
// (one client per thread) and raw sockets for what PoseClient would not send.
// The daemon's clock on loopback is this host's CLOCK_MONOTONIC.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "server/base/clock.h"
#include "tests/net/pose_server_fixture.h"
#include "tests/net/raw_client.h"
#include "tests/temp_dir.h"

namespace cvbar::nettest {
namespace {

constexpr int64_t kMs = 1'000'000;

SwapBarrierRequest Req(const std::string& group, uint64_t frame, uint32_t members,
                       int64_t deadline_ns) {
  return {.group = group, .frame = frame, .members = members, .deadline_ns = deadline_ns};
}

v1::Message BarrierQuery(uint64_t id, const SwapBarrierRequest& r) {
  v1::Message m;
  m.mutable_query()->set_request_id(id);
  ToProto(r, m.mutable_query()->mutable_swap_barrier());
  return m;
}

// Reads until the Reply to `id` (skipping others); empty on EOF or timeout.
std::optional<v1::Reply> ReplyTo(RawClient& c, uint64_t id) {
  for (;;) {
    std::optional<v1::Message> m = c.ReadUntil(v1::Message::kReply);
    if (!m) return std::nullopt;
    if (m->reply().request_id() == id) return m->reply();
  }
}

// Sends a report and makes sure the server has taken it: another query on
// the same connection is answered while the report is held.
void ReportHeld(RawClient& c, uint64_t id, const SwapBarrierRequest& r) {
  ASSERT_TRUE(c.Send(BarrierQuery(id, r)));
  ASSERT_TRUE(c.Send(ListQuery(id + 1)));
  std::optional<v1::Message> m = c.ReadUntil(v1::Message::kReply);
  ASSERT_TRUE(m.has_value());
  ASSERT_EQ(m->reply().request_id(), id + 1) << "the report was answered at once";
}

class SwapBarrierTest : public PoseServerTest {
 protected:
  void SetUp() override {
    PoseServer::Options o;
    o.max_clients = 100;
    StartServer(o);
  }
  std::unique_ptr<PoseClient> Client() {
    auto c = std::make_unique<PoseClient>(ClientOptions());
    EXPECT_TRUE(c->Connect().ok());
    return c;
  }
  // Each client reports its request from a thread of its own.
  static std::vector<Result<SwapBarrierResult>> Together(
      const std::vector<std::unique_ptr<PoseClient>>& clients,
      const std::vector<SwapBarrierRequest>& requests) {
    std::vector<std::optional<Result<SwapBarrierResult>>> got(clients.size());
    std::vector<std::thread> threads;
    for (size_t i = 0; i < clients.size(); ++i)
      threads.emplace_back([&, i] { got[i] = clients[i]->SwapBarrier(requests[i]); });
    for (auto& t : threads) t.join();
    std::vector<Result<SwapBarrierResult>> out;
    for (auto& g : got) out.push_back(*g);
    return out;
  }
};

TEST_F(SwapBarrierTest, MembersAreReleasedTogetherWithOneReleaseTime) {
  for (uint32_t n : {2u, 4u}) {
    std::vector<std::unique_ptr<PoseClient>> clients;
    for (uint32_t i = 0; i < n; ++i) clients.push_back(Client());
    const int64_t deadline = MonotonicNowNs() + 900 * kMs;
    const std::string group = "wall-" + std::to_string(n);
    const std::vector<SwapBarrierRequest> reqs(n, Req(group, 7, n, deadline));
    const std::vector<Result<SwapBarrierResult>> got = Together(clients, reqs);
    for (uint32_t i = 0; i < n; ++i) {
      ASSERT_TRUE(got[i].ok()) << got[i].status().ToString();
      EXPECT_TRUE(got[i]->complete) << "member " << i << " of " << n;
      EXPECT_EQ(got[i]->arrived, n);
      EXPECT_EQ(got[i]->frame, 7u);
      EXPECT_EQ(got[i]->release_ns, got[0]->release_ns);
    }
    EXPECT_LT(got[0]->release_ns, deadline);  // released by the last arrival, not the deadline
  }
}

TEST_F(SwapBarrierTest, OneMemberIsReleasedAtOnce) {
  std::unique_ptr<PoseClient> c = Client();
  Result<SwapBarrierResult> r = c->SwapBarrier(Req("solo", 1, 1, 0));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->complete);
  EXPECT_EQ(r->arrived, 1u);
}

TEST_F(SwapBarrierTest, DeadlineReleasesWithoutTheMissingMemberThenLateReportsReturnAtOnce) {
  std::vector<std::unique_ptr<PoseClient>> clients;
  for (int i = 0; i < 2; ++i) clients.push_back(Client());
  const int64_t deadline = MonotonicNowNs() + 200 * kMs;
  const std::vector<Result<SwapBarrierResult>> got =
      Together(clients, {Req("cave", 40, 3, deadline), Req("cave", 40, 3, deadline)});
  for (const auto& g : got) {
    ASSERT_TRUE(g.ok()) << g.status().ToString();
    EXPECT_FALSE(g->complete);
    EXPECT_EQ(g->arrived, 2u);
    EXPECT_GE(g->release_ns, deadline);  // held until the deadline, not longer needed
    EXPECT_EQ(g->release_ns, got[0]->release_ns);
  }
  // The third member comes late with frame 40, or older: answered at once,
  // not counted; it is not held until its own deadline.
  std::unique_ptr<PoseClient> late = Client();
  for (uint64_t frame : {40u, 39u}) {
    const int64_t own_deadline = MonotonicNowNs() + 900 * kMs;
    Result<SwapBarrierResult> r = late->SwapBarrier(Req("cave", frame, 3, own_deadline));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_FALSE(r->complete);
    EXPECT_EQ(r->arrived, 0u);
    EXPECT_EQ(r->frame, frame);
    EXPECT_LT(r->release_ns, own_deadline);
  }
  // Frame 41: all three, complete.
  clients.push_back(std::move(late));
  const int64_t next = MonotonicNowNs() + 900 * kMs;
  for (const auto& g :
       Together(clients, std::vector<SwapBarrierRequest>(3, Req("cave", 41, 3, next)))) {
    ASSERT_TRUE(g.ok()) << g.status().ToString();
    EXPECT_TRUE(g->complete);
    EXPECT_EQ(g->arrived, 3u);
  }
}

TEST_F(SwapBarrierTest, ANewerFrameReleasesTheWaitingRound) {
  RawClient behind(server_->port());
  ASSERT_TRUE(behind.Read().has_value());  // Hello
  const int64_t deadline = MonotonicNowNs() + 900 * kMs;
  ReportHeld(behind, 1, Req("pair", 10, 2, deadline));
  // The other member skipped 10: the round for 10 cannot complete.
  std::unique_ptr<PoseClient> ahead = Client();
  std::optional<Result<SwapBarrierResult>> ahead_got;
  std::thread t([&] { ahead_got = ahead->SwapBarrier(Req("pair", 11, 2, deadline)); });
  std::optional<v1::Reply> r10 = ReplyTo(behind, 1);
  ASSERT_TRUE(r10.has_value());
  ASSERT_EQ(r10->result_case(), v1::Reply::kSwapBarrier);
  EXPECT_FALSE(r10->swap_barrier().complete());
  EXPECT_EQ(r10->swap_barrier().arrived(), 1u);
  EXPECT_EQ(r10->swap_barrier().frame(), 10u);
  EXPECT_LT(r10->swap_barrier().release_ns(), deadline);
  // The member that was behind rejoins at 11.
  ASSERT_TRUE(behind.Send(BarrierQuery(3, Req("pair", 11, 2, deadline))));
  std::optional<v1::Reply> r11 = ReplyTo(behind, 3);
  t.join();
  ASSERT_TRUE(r11.has_value());
  EXPECT_TRUE(r11->swap_barrier().complete());
  ASSERT_TRUE(ahead_got->ok()) << ahead_got->status().ToString();
  EXPECT_TRUE((*ahead_got)->complete);
  EXPECT_EQ((*ahead_got)->release_ns, r11->swap_barrier().release_ns());
}

TEST_F(SwapBarrierTest, AMemberThatDisconnectsLeavesTheGroup) {
  {
    RawClient gone(server_->port());
    ASSERT_TRUE(gone.Read().has_value());
    ReportHeld(gone, 1, Req("left", 5, 2, MonotonicNowNs() + 900 * kMs));
  }
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 0; }));
  // Had it stayed, this report would complete the round at once.
  std::unique_ptr<PoseClient> c = Client();
  const int64_t deadline = MonotonicNowNs() + 100 * kMs;
  Result<SwapBarrierResult> r = c->SwapBarrier(Req("left", 5, 2, deadline));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->complete);
  EXPECT_EQ(r->arrived, 1u);
  EXPECT_GE(r->release_ns, deadline);
}

TEST_F(SwapBarrierTest, HostileFieldsGetOneLineErrorsAndEveryoneKeepsWorking) {
  RawClient raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());
  std::unique_ptr<PoseClient> other = Client();
  const int64_t now = MonotonicNowNs();
  struct Case {
    SwapBarrierRequest req;
    const char* prefix;
  };
  const std::vector<Case> cases = {
      {Req("", 1, 2, 0), "swap_barrier.group: "},
      {Req(std::string(65, 'g'), 1, 2, 0), "swap_barrier.group: "},
      {Req(std::string("a\x01\nb", 4), 1, 2, 0), "swap_barrier.group: "},
      {Req("g", 1, 0, 0), "swap_barrier.members: "},
      {Req("g", 1, 65, 0), "swap_barrier.members: "},
      {Req("g", 1, 0xffffffffu, 0), "swap_barrier.members: "},
      {Req("g", 1, 2, now + 5'000 * kMs), "swap_barrier.deadline_ns: "},
      {Req("g", 1, 2, now - 5'000 * kMs), "swap_barrier.deadline_ns: "},
      {Req("g", 1, 2, INT64_MAX), "swap_barrier.deadline_ns: "},
      {Req("g", 1, 2, INT64_MIN), "swap_barrier.deadline_ns: "},
  };
  uint64_t id = 1;
  for (const Case& c : cases) {
    ASSERT_TRUE(raw.Send(BarrierQuery(id, c.req)));
    std::optional<v1::Reply> r = ReplyTo(raw, id);
    ASSERT_TRUE(r.has_value()) << c.prefix;
    ASSERT_EQ(r->result_case(), v1::Reply::kError) << c.prefix;
    EXPECT_EQ(r->error().code(), v1::ERROR_CODE_INVALID_ARGUMENT);
    EXPECT_EQ(r->error().message().rfind(c.prefix, 0), 0u) << r->error().message();
    EXPECT_EQ(r->error().message().find('\n'), std::string::npos) << r->error().message();
    ++id;
  }
  // A second report while one is held; a report that disagrees on members.
  ReportHeld(raw, 100, Req("held", 3, 2, MonotonicNowNs() + 900 * kMs));
  ASSERT_TRUE(raw.Send(BarrierQuery(102, Req("held", 4, 2, 0))));
  std::optional<v1::Reply> twice = ReplyTo(raw, 102);
  ASSERT_TRUE(twice.has_value());
  EXPECT_EQ(twice->error().code(), v1::ERROR_CODE_FAILED_PRECONDITION);
  EXPECT_EQ(twice->error().message().rfind("swap_barrier: ", 0), 0u) << twice->error().message();
  Result<SwapBarrierResult> mismatch = other->SwapBarrier(Req("held", 3, 4, 0));
  ASSERT_FALSE(mismatch.ok());
  EXPECT_EQ(mismatch.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(mismatch.status().message().rfind("swap_barrier.members: group 'held' waits for 2", 0),
            0u)
      << mismatch.status().message();
  // Both sessions still work: the held report completes with the right one.
  Result<SwapBarrierResult> ok = other->SwapBarrier(Req("held", 3, 2, 0));
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_TRUE(ok->complete);
  std::optional<v1::Reply> held = ReplyTo(raw, 100);
  ASSERT_TRUE(held.has_value());
  EXPECT_TRUE(held->swap_barrier().complete());
  ASSERT_TRUE(raw.Send(ListQuery(200)));
  EXPECT_TRUE(ReplyTo(raw, 200).has_value());
  EXPECT_TRUE(other->GetPose("head").ok());
}

TEST_F(SwapBarrierTest, GroupsAreBoundedAndIdleOnesGiveWay) {
  std::vector<std::unique_ptr<RawClient>> waiting;
  const int64_t deadline = MonotonicNowNs() + 900 * kMs;
  for (int i = 0; i < 64; ++i) {
    waiting.push_back(std::make_unique<RawClient>(server_->port()));
    ASSERT_TRUE(waiting.back()->Read().has_value());
    ReportHeld(*waiting.back(), 1, Req("g" + std::to_string(i), 1, 2, deadline));
  }
  std::unique_ptr<PoseClient> c = Client();
  Result<SwapBarrierResult> full = c->SwapBarrier(Req("one-too-many", 1, 1, 0));
  ASSERT_FALSE(full.ok());
  EXPECT_EQ(full.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(full.status().message().rfind("swap_barrier.group: 64 groups", 0), 0u);
  waiting.pop_back();  // g63 is left without reports: idle, it gives way
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 64; }));  // 63 raw + c
  Result<SwapBarrierResult> now_fits = c->SwapBarrier(Req("one-too-many", 1, 1, 0));
  ASSERT_TRUE(now_fits.ok()) << now_fits.status().ToString();
  EXPECT_TRUE(now_fits->complete);
}

TEST_F(SwapBarrierTest, StoppingTheServerWithReportsHeld) {
  std::unique_ptr<PoseClient> c = Client();
  std::optional<Result<SwapBarrierResult>> got;
  std::thread t([&] { got = c->SwapBarrier(Req("stop", 1, 2, 0)); });
  // Held or not yet sent when the server stops: the call fails either way.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  server_->Stop();
  t.join();
  EXPECT_FALSE(got->ok());
  EXPECT_EQ(got->status().code(), StatusCode::kUnavailable) << got->status().ToString();
}

// With tokens, a read token may use the barrier; before authenticating it is refused.
TEST(SwapBarrierAccess, ReadRoleMayUseItUnauthenticatedMayNot) {
  testing_util::TempDir dir;
  const std::string tokens = dir.File("tokens");
  std::ofstream(tokens) << "read read-token-0123456789\n";
  ::chmod(tokens.c_str(), 0600);
  FakePoseService service;
  PoseServer::Options o;
  o.port = 0;
  o.token_file = tokens;
  PoseServer server(&service, o);
  ASSERT_TRUE(server.Start().ok());
  PoseClient reader({.host = "127.0.0.1", .port = server.port(), .token = "read-token-0123456789"});
  ASSERT_TRUE(reader.Connect().ok());
  Result<SwapBarrierResult> r = reader.SwapBarrier(Req("ro", 1, 1, 0));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->complete);

  RawClient anon(server.port());
  ASSERT_TRUE(anon.Read().has_value());
  ASSERT_TRUE(anon.Send(BarrierQuery(1, Req("ro", 2, 1, 0))));
  std::optional<v1::Reply> refused = ReplyTo(anon, 1);
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ(refused->error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
}

}  // namespace
}  // namespace cvbar::nettest
