// The frame lock (client/render/frame_lock.h): the schedule's display times
// (exact integers), the frame at or after a time (its inverse), members with
// different clock offsets picking the same frame, skipping when late, the
// rate from Hz and the option checks; then FrameLock against a real pose
// server, with and without the swap barrier.
#include "client/render/frame_lock.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include "server/base/clock.h"
#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

constexpr int64_t kS = 1'000'000'000;

TEST(LockSchedule, DisplayTimesAreExactIntegers) {
  const LockSchedule s60{{60, 1}, 0};
  EXPECT_EQ(LockDisplayNs(s60, 0), 0);
  EXPECT_EQ(LockDisplayNs(s60, 1), 16'666'666);
  EXPECT_EQ(LockDisplayNs(s60, 3), 50'000'000);
  EXPECT_EQ(LockDisplayNs(s60, 60), kS);
  EXPECT_EQ(LockDisplayNs(s60, 60 * 3600 * 24 * 365), int64_t{3600} * 24 * 365 * kS);
  const LockSchedule ntsc{{60000, 1001}, 5 * kS};
  EXPECT_EQ(LockDisplayNs(ntsc, 1), 5 * kS + 16'683'333);
  EXPECT_EQ(LockDisplayNs(ntsc, 60000), 5 * kS + 1001 * kS);  // no drift over 1001 s
  EXPECT_EQ(LockDisplayNs(s60, ~uint64_t{0}), INT64_MAX);     // saturates
}

TEST(LockSchedule, FrameAtOrAfterIsTheInverse) {
  std::mt19937_64 rng(18);
  for (const LockSchedule& s : {LockSchedule{{60, 1}, 0}, LockSchedule{{60000, 1001}, 123},
                                LockSchedule{{120, 1}, 7 * kS}, LockSchedule{{75500, 1000}, 0}}) {
    EXPECT_EQ(LockFrameAtOrAfter(s, s.epoch_ns - 5), 0u);
    for (int i = 0; i < 2000; ++i) {
      // Up to ten years of daemon uptime.
      const int64_t t =
          s.epoch_ns + static_cast<int64_t>(rng() % (uint64_t{10} * 365 * 86400 * kS));
      const uint64_t k = LockFrameAtOrAfter(s, t);
      ASSERT_GE(LockDisplayNs(s, k), t);
      if (k > 0) {
        ASSERT_LT(LockDisplayNs(s, k - 1), t);
      }
      // At a display time exactly: that frame; one ns later: the next.
      const int64_t tk = LockDisplayNs(s, k);
      ASSERT_EQ(LockFrameAtOrAfter(s, tk), k);
      ASSERT_EQ(LockFrameAtOrAfter(s, tk + 1), k + 1);
    }
  }
}

TEST(LockSchedule, MembersWithDifferentClockOffsetsPickTheSameFrame) {
  const LockSchedule s{{60000, 1001}, 0};
  const int64_t daemon_now = 4321 * kS + 777;
  const int64_t lead = 8'000'000;
  std::vector<LockedFrame> got;
  for (int64_t offset : {int64_t{0}, 5 * kS, -3 * kS, int64_t{123'456'789}}) {
    ClockEstimate clock;
    clock.offset_ns = offset;
    clock.samples = 1;
    got.push_back(NextLockedFrame(s, clock, daemon_now - offset, lead));
    EXPECT_EQ(got.back().display_client_ns, got.back().display_daemon_ns - offset);
  }
  for (const LockedFrame& f : got) {
    EXPECT_EQ(f.index, got[0].index);
    EXPECT_EQ(f.display_daemon_ns, got[0].display_daemon_ns);
    EXPECT_EQ(f.skipped, 0u);
  }
  // The smallest such frame: shown at or after now + lead, the one before it not.
  EXPECT_GE(got[0].display_daemon_ns, daemon_now + lead);
  EXPECT_LT(LockDisplayNs(s, got[0].index - 1), daemon_now + lead);
}

TEST(LockSchedule, ALateMemberSkipsAnEarlyOneTakesTheNextFrame) {
  const LockSchedule s{{60, 1}, 0};
  ClockEstimate clock;
  clock.samples = 1;
  // Frame 10 was last; now is past frame 13's display time: 11..13 are dropped.
  const int64_t now = LockDisplayNs(s, 13) + 1;
  const LockedFrame late = NextLockedFrame(s, clock, now, 0, 10);
  EXPECT_EQ(late.index, 14u);
  EXPECT_EQ(late.skipped, 3u);
  EXPECT_EQ(late.display_daemon_ns, LockDisplayNs(s, 14));
  // Frame 10 was last and the schedule says 9 (asked early): 11, nothing skipped.
  const LockedFrame early = NextLockedFrame(s, clock, LockDisplayNs(s, 8) + 1, 0, 10);
  EXPECT_EQ(early.index, 11u);
  EXPECT_EQ(early.skipped, 0u);
  // The lead moves the frame: a renderer that needs 40 ms at 60 Hz aims three frames on.
  const LockedFrame lead = NextLockedFrame(s, clock, LockDisplayNs(s, 20), 40'000'000);
  EXPECT_EQ(lead.index, 23u);
}

TEST(FrameRate, FromHzPicksTheExactFraction) {
  Result<FrameRate> r60 = FrameRateFromHz(60);
  ASSERT_TRUE(r60.ok());
  EXPECT_EQ(r60->num, 60u);
  EXPECT_EQ(r60->den, 1u);
  for (double hz : {59.94, 60000.0 / 1001}) {
    Result<FrameRate> r = FrameRateFromHz(hz);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->num, 60000u) << hz;
    EXPECT_EQ(r->den, 1001u) << hz;
  }
  Result<FrameRate> odd = FrameRateFromHz(75.5);
  ASSERT_TRUE(odd.ok());
  EXPECT_EQ(odd->num, 75500u);
  EXPECT_EQ(odd->den, 1000u);
  for (double bad : {0.5, 1001.0, -60.0, std::nan("")}) {
    Result<FrameRate> r = FrameRateFromHz(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().message().rfind("frame_lock.rate: ", 0), 0u) << r.status().message();
  }
}

TEST(FrameLockOptions, CheckNamesTheField) {
  FrameLock::Options o;
  EXPECT_TRUE(o.Check().ok());
  const auto field_of = [](FrameLock::Options bad) { return bad.Check().message(); };
  FrameLock::Options a = o;
  a.rate = {0, 1};
  EXPECT_EQ(field_of(a).rfind("frame_lock.rate: ", 0), 0u);
  a.rate = {5000, 1};
  EXPECT_EQ(field_of(a).rfind("frame_lock.rate: ", 0), 0u);
  FrameLock::Options b = o;
  b.epoch_ns = -1;
  EXPECT_EQ(field_of(b).rfind("frame_lock.epoch_ns: ", 0), 0u);
  FrameLock::Options c = o;
  c.group = std::string(65, 'x');
  EXPECT_EQ(field_of(c).rfind("frame_lock.group: ", 0), 0u);
  FrameLock::Options d = o;
  d.members = 0;
  EXPECT_EQ(field_of(d).rfind("frame_lock.members: ", 0), 0u);
  FrameLock::Options e = o;
  e.clock_sync_interval_ms = 0;
  EXPECT_EQ(field_of(e).rfind("frame_lock.clock_sync_interval_ms: ", 0), 0u);
}

class FrameLockTest : public ::testing::Test {
 protected:
  void SetUp() override {
    PoseServer::Options o;
    o.port = 0;
    server_ = std::make_unique<PoseServer>(&service_, o);
    ASSERT_TRUE(server_->Start().ok());
  }
  PoseClient::Options Client() const {
    return {.host = "127.0.0.1", .port = server_->port(), .client_name = "frame-lock"};
  }

  nettest::FakePoseService service_;
  std::unique_ptr<PoseServer> server_;
};

TEST_F(FrameLockTest, WithoutABarrierFramesFollowTheSchedule) {
  Result<std::unique_ptr<FrameLock>> lock = FrameLock::Create(Client(), FrameLock::Options{});
  ASSERT_TRUE(lock.ok()) << lock.status().ToString();
  uint64_t last = 0;
  for (int i = 0; i < 5; ++i) {
    Result<LockedFrame> f = (*lock)->Next(2'000'000);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    if (i > 0) {
      EXPECT_GT(f->index, last);
    }
    last = f->index;
    EXPECT_EQ(f->display_daemon_ns, LockDisplayNs((*lock)->schedule(), f->index));
    Result<BarrierOutcome> b = (*lock)->Ready(f->index);
    ASSERT_TRUE(b.ok());
    EXPECT_TRUE(b->complete);
  }
  Result<LockedFrame> bad = (*lock)->Next(2 * kS);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message().rfind("frame_lock.lead_ns: ", 0), 0u);
}

TEST_F(FrameLockTest, TwoMembersOfABarrierReleaseTheirFramesTogether) {
  FrameLock::Options lo;
  lo.rate = {60, 1};
  lo.group = "pair";
  lo.members = 2;
  constexpr int kFrames = 12;
  struct Seen {
    uint64_t index;
    BarrierOutcome outcome;
  };
  std::vector<std::vector<Seen>> seen(2);
  std::vector<std::unique_ptr<FrameLock>> locks;
  for (int m = 0; m < 2; ++m) {
    Result<std::unique_ptr<FrameLock>> l = FrameLock::Create(Client(), lo);
    ASSERT_TRUE(l.ok()) << l.status().ToString();
    locks.push_back(std::move(l).value());
  }
  std::vector<std::thread> threads;
  for (int m = 0; m < 2; ++m) {
    threads.emplace_back([&, m] {
      for (int i = 0; i < kFrames; ++i) {
        Result<LockedFrame> f = locks[m]->Next(4'000'000);
        ASSERT_TRUE(f.ok()) << f.status().ToString();
        // Paced: Next returns no earlier than display time - lead.
        EXPECT_GE(locks[m]->client().NowNs(), f->display_client_ns - 4'000'000);
        Result<BarrierOutcome> b = locks[m]->Ready(f->index);
        ASSERT_TRUE(b.ok()) << b.status().ToString();
        seen[m].push_back({f->index, *b});
      }
    });
  }
  for (auto& t : threads) t.join();
  // Both members' complete releases of a frame are one release; a complete
  // one counted both. The threads may straddle a frame boundary now and then
  // (then that frame is incomplete), never on every frame.
  int complete = 0;
  for (const Seen& a : seen[0]) {
    if (!a.outcome.complete) continue;
    ++complete;
    EXPECT_EQ(a.outcome.arrived, 2u);
    bool found = false;
    for (const Seen& b : seen[1]) {
      if (b.index != a.index) continue;
      found = true;
      EXPECT_TRUE(b.outcome.complete);
      EXPECT_EQ(b.outcome.release_daemon_ns, a.outcome.release_daemon_ns);
    }
    EXPECT_TRUE(found) << "frame " << a.index << " complete for one member only";
  }
  EXPECT_GT(complete, 0);
}

}  // namespace
}  // namespace cvbar
