#include "client/pose/clock_sync.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <limits>
#include <random>

namespace cvbar {
namespace {

// One exchange against a daemon whose clock is client + offset: the query
// takes `out_ns` on the wire, the daemon `hold_ns`, the answer `back_ns`.
ClockSample Exchange(int64_t t0, int64_t offset, int64_t out_ns, int64_t hold_ns, int64_t back_ns) {
  const int64_t t1 = t0 + out_ns + offset;
  const int64_t t2 = t1 + hold_ns;
  const int64_t t3 = t0 + out_ns + hold_ns + back_ns;
  return {t0, t1, t2, t3};
}

TEST(ClockSync, SymmetricDelaysGiveTheExactOffset) {
  ClockSync sync;
  const int64_t offset = 5'000'000'123;
  const ClockSample s = Exchange(1'000'000, offset, 1'000'000, 50'000, 1'000'000);
  ASSERT_TRUE(sync.Add(s).ok());
  const ClockEstimate e = sync.Estimate(s.client_receive_ns);
  EXPECT_EQ(e.offset_ns, offset);
  EXPECT_EQ(e.rtt_ns, 2'000'000);  // the daemon's 50 us hold is not wire time
  EXPECT_EQ(e.uncertainty_ns, 1'000'000);
  EXPECT_EQ(e.samples, 1);
}

TEST(ClockSync, AsymmetricDelaysStayWithinTheUncertainty) {
  ClockSync sync;
  const int64_t offset = -250'000'000;
  // 3 ms out, 1 ms back: theta is off by (3 - 1) / 2 = 1 ms, the bound is 2 ms.
  const ClockSample s = Exchange(42, offset, 3'000'000, 0, 1'000'000);
  ASSERT_TRUE(sync.Add(s).ok());
  const ClockEstimate e = sync.Estimate(s.client_receive_ns);
  EXPECT_EQ(e.offset_ns, offset + 1'000'000);
  EXPECT_EQ(e.uncertainty_ns, 2'000'000);
  EXPECT_LE(std::llabs(e.offset_ns - offset), e.uncertainty_ns);
}

TEST(ClockSync, MinimumDelayFilterPicksTheFastestExchange) {
  ClockSync sync;
  const int64_t offset = 3'700'000'000;
  // Slow, lopsided exchanges (queueing on one leg), one fast symmetric one.
  ASSERT_TRUE(sync.Add(Exchange(0, offset, 9'000'000, 0, 100'000)).ok());
  ASSERT_TRUE(sync.Add(Exchange(20'000'000, offset, 100'000, 0, 7'000'000)).ok());
  ASSERT_TRUE(sync.Add(Exchange(40'000'000, offset, 20'000, 5'000, 20'000)).ok());  // best
  ASSERT_TRUE(sync.Add(Exchange(60'000'000, offset, 4'000'000, 0, 300'000)).ok());
  const ClockEstimate e = sync.Estimate(70'000'000);
  EXPECT_EQ(e.offset_ns, offset);
  EXPECT_EQ(e.rtt_ns, 40'000);
  EXPECT_EQ(e.samples, 4);
}

TEST(ClockSync, RandomQueueingNeverEscapesTheBound) {
  std::mt19937 rng(7);
  std::exponential_distribution<double> queue(1.0 / 2e6);  // mean 2 ms per leg
  ClockSync sync({.window = 16, .max_drift_ppm = 0});
  const int64_t offset = -123'456'789'012;
  int64_t t = 0;
  for (int i = 0; i < 200; ++i) {
    const ClockSample s = Exchange(t, offset, 30'000 + static_cast<int64_t>(queue(rng)), 10'000,
                                   30'000 + static_cast<int64_t>(queue(rng)));
    ASSERT_TRUE(sync.Add(s).ok());
    const ClockEstimate e = sync.Estimate(s.client_receive_ns);
    ASSERT_LE(std::llabs(e.offset_ns - offset), e.uncertainty_ns) << "exchange " << i;
    EXPECT_LE(e.samples, 16);
    t = s.client_receive_ns + 1'000'000;
  }
}

TEST(ClockSync, TheWindowForgetsOldSamples) {
  ClockSync sync({.window = 4, .max_drift_ppm = 0});
  ASSERT_TRUE(sync.Add(Exchange(0, 1000, 10, 0, 10)).ok());  // fastest, offset 1000
  for (int i = 1; i <= 4; ++i)
    ASSERT_TRUE(sync.Add(Exchange(i * 1'000'000, 2000, 500, 0, 500)).ok());
  const ClockEstimate e = sync.Estimate(10'000'000);
  EXPECT_EQ(e.offset_ns, 2000);  // the fast one fell out of the window
  EXPECT_EQ(e.samples, 4);
}

TEST(ClockSync, UncertaintyGrowsWithTheSampleAge) {
  ClockSync sync({.window = 16, .max_drift_ppm = 100});
  const ClockSample s = Exchange(0, 0, 1000, 0, 1000);
  ASSERT_TRUE(sync.Add(s).ok());
  EXPECT_EQ(sync.Estimate(s.client_receive_ns).uncertainty_ns, 1000);
  // 10 s later at 100 ppm: 1 ms more.
  EXPECT_EQ(sync.Estimate(s.client_receive_ns + 10'000'000'000).uncertainty_ns, 1'001'000);
}

TEST(ClockSync, ImpossibleSamplesAreRefusedAndNoSampleIsNoEstimate) {
  ClockSync sync;
  EXPECT_FALSE(sync.Estimate(0).valid());
  Status s = sync.Add({100, 5, 6, 50});  // answered before it was sent
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("client_receive_ns"), std::string::npos) << s.message();
  s = sync.Add({100, 9, 5, 200});  // the daemon sent before it received
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("server_send_ns"), std::string::npos) << s.message();
  EXPECT_EQ(sync.size(), 0u);
}

TEST(ClockSync, OffsetOfHugeClockValuesDoesNotOverflow) {
  // (t1 - t0) + (t2 - t3) is below -2^63 here; each half is not.
  const int64_t t0 = int64_t{1} << 61;
  const int64_t t1 = -(int64_t{1} << 62);
  const ClockSample s{t0, t1, t1, t0 + 20};
  const __int128 want = ((__int128{t1} - t0) + (__int128{t1} - (t0 + 20))) / 2;
  EXPECT_EQ(static_cast<__int128>(ClockSync::Offset(s)), want);
  EXPECT_EQ(ClockSync::Delay(s), 20);
}

// The daemon's t1, t2 come off the network: extreme values must be refused
// before any arithmetic (the old code computed t3 - t0 = INT64_MAX - INT64_MIN,
// signed overflow, which UBSan reports), and the window stays as it was.
TEST(ClockSync, HostileTimestampsAreRefusedWithoutOverflow) {
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
  ClockSync sync;
  const ClockSample good = Exchange(1'000'000, 5'000, 1'000, 0, 1'000);
  ASSERT_TRUE(sync.Add(good).ok());
  const ClockSample hostile[] = {
      {kMin, 0, 0, kMax},            // t3 - t0 overflows
      {0, kMin, kMax, 1},            // t2 - t1 overflows
      {kMax - 5, kMin, kMin, kMax},  // t1 - t0 overflows
      {0, kMin, kMin, 1},            // t2 - t3 overflows
      {kMin, kMax, kMax, kMin + 1},  // t1 - t0 overflows the other way
      {0, 0, 0, int64_t{20} << 30},  // a 21 s round trip: implausible
  };
  for (const ClockSample& h : hostile) {
    const Status st = sync.Add(h);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument)
        << h.client_send_ns << " " << h.server_receive_ns << " " << h.server_send_ns << " "
        << h.client_receive_ns;
    EXPECT_EQ(st.message().rfind("clock sample: ", 0), 0u) << st.message();
  }
  EXPECT_EQ(sync.size(), 1u);
  EXPECT_EQ(sync.Estimate(good.client_receive_ns).offset_ns, 5'000);
  // The largest offsets that fit are still accepted: the clocks may be far apart.
  ASSERT_TRUE(sync.Add({0, kMax - 10, kMax - 10, 20}).ok());
  // Any "now" is safe: the age is not an int64 difference, the bound saturates.
  for (int64_t now : {kMin, int64_t{0}, kMax}) {
    const ClockEstimate e = sync.Estimate(now);
    EXPECT_TRUE(e.valid());
    EXPECT_GE(e.uncertainty_ns, 0) << now;
  }
}

}  // namespace
}  // namespace cvbar
