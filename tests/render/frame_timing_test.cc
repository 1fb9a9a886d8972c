// Frame timing of presented runs (client/render/frame_timing.h): the
// stages of a frame and their identity, LatencyStats' percentiles, exit line
// and overlay line, and VblankClock's period (window system's, from the
// vblank counter, from the shown times) and next vblank.
#include "client/render/frame_timing.h"

#include <gtest/gtest.h>

#include <string>

namespace cvbar {
namespace {

constexpr int64_t kMs = 1'000'000;

// A frame whose stages take the given ms, starting at t0 (capture 0: none).
FrameTimes Frame(int64_t t0, double pose_age, double submit, double render, double warp,
                 double present, bool capture = true) {
  FrameTimes t;
  int64_t at = t0;
  t.capture_ns = capture ? at : 0;
  at += capture ? int64_t(pose_age * kMs) : 0;
  t.sampled_ns = at;
  t.render_start_ns = at += int64_t(submit * kMs);
  t.render_end_ns = at += int64_t(render * kMs);
  t.warp_end_ns = at += int64_t(warp * kMs);
  t.shown_ns = at += int64_t(present * kMs);
  t.target_ns = t.shown_ns - 2 * kMs;
  return t;
}

TEST(FrameTimes, TheStagesAddUpToTheTotal) {
  const FrameTimes t = Frame(1'000 * kMs, 8, 0.5, 17, 1.5, 14);
  EXPECT_EQ(t.pose_age(), 8 * kMs);
  EXPECT_EQ(t.submit(), kMs / 2);
  EXPECT_EQ(t.render(), 17 * kMs);
  EXPECT_EQ(t.warp(), 3 * kMs / 2);
  EXPECT_EQ(t.present(), 14 * kMs);
  EXPECT_EQ(t.total(), 41 * kMs);
  EXPECT_EQ(t.pose_age() + t.submit() + t.render() + t.warp() + t.present(), t.total());
  // Without a capture time the total starts at the sample, pose age 0.
  const FrameTimes s = Frame(1'000 * kMs, 8, 0.5, 17, 1.5, 14, /*capture=*/false);
  EXPECT_EQ(s.pose_age(), 0);
  EXPECT_EQ(s.total(), 33 * kMs);
  EXPECT_EQ(s.pose_age() + s.submit() + s.render() + s.warp() + s.present(), s.total());
}

TEST(LatencyStats, PercentilesAreOfTheRecordedFrames) {
  LatencyStats stats;
  EXPECT_EQ(stats.count(), 0u);
  EXPECT_FALSE(stats.has_capture());
  EXPECT_EQ(stats.PercentileMs(&FrameTimes::total, 0.5), 0);
  // Totals 1..100 ms (present = k ms), in a scrambled order.
  for (int i = 0; i < 100; ++i) {
    const int k = 1 + (i * 37) % 100;
    stats.Add(Frame(int64_t(i) * 1000 * kMs, 0, 0, 0, 0, k, /*capture=*/false));
  }
  ASSERT_EQ(stats.count(), 100u);
  // The nearest rank of q over n: the round(q (n - 1))-th smallest.
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::total, 0.0), 1);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::total, 0.5), 51);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::total, 0.99), 99);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::total, 1.0), 100);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::present, 0.5), 51);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::render, 0.5), 0);
  EXPECT_FALSE(stats.has_capture());
}

TEST(LatencyStats, KeepsTheLastMaxFrames) {
  LatencyStats stats(10);
  for (int i = 0; i < 25; ++i) {
    FrameTimes t = Frame(0, 1, 0, 0, 0, i);
    t.index = uint64_t(i);
    stats.Add(t);
  }
  ASSERT_EQ(stats.count(), 10u);
  EXPECT_EQ(stats.frames().front().index, 15u);
  EXPECT_EQ(stats.frames().back().index, 24u);
  EXPECT_DOUBLE_EQ(stats.PercentileMs(&FrameTimes::present, 0.0), 15);
}

TEST(LatencyStats, FormatNamesTheMeasureTheClockAndEveryStage) {
  LatencyStats stats;
  for (int i = 1; i <= 3; ++i) stats.Add(Frame(int64_t(i) * 100 * kMs, 1, 2, 3, 4, 5));
  EXPECT_TRUE(stats.has_capture());
  EXPECT_EQ(stats.Format("x11-present"),
            "render: motion-to-photon p50 15.0 ms, p99 15.0 ms over 3 frames (capture -> shown, "
            "x11-present); p50 pose age 1.0, submit 2.0, render 3.0, warp 4.0, present 5.0 ms; "
            "sample -> shown p50 14.0 ms, p99 14.0 ms\n");
  // One frame without a capture time: the total is sample -> shown.
  stats.Add(Frame(500 * kMs, 1, 2, 3, 4, 5, /*capture=*/false));
  EXPECT_FALSE(stats.has_capture());
  const std::string line = stats.Format("queue-present");
  EXPECT_EQ(line.rfind("render: sample-to-photon p50 ", 0), 0u) << line;
  EXPECT_NE(line.find("over 4 frames (no capture time: sample -> shown, queue-present)"),
            std::string::npos)
      << line;
}

TEST(LatencyStats, TheOverlayLineIsOfTheLast120Frames) {
  LatencyStats stats;
  EXPECT_EQ(stats.OverlayLine(), "M2P 0/0 MS");
  for (int i = 0; i < 80; ++i) stats.Add(Frame(0, 0, 0, 0, 0, 900));
  for (int i = 0; i < 117; ++i) stats.Add(Frame(0, 0, 0, 0, 0, 10));
  for (int i = 0; i < 3; ++i) stats.Add(Frame(0, 0, 0, 0, 0, 52));
  EXPECT_EQ(stats.OverlayLine(), "M2P 10/52 MS");
}

TEST(VblankClock, AKnownPeriodIsUsedAsItIs) {
  VblankClock clock(16'666'667);
  EXPECT_EQ(clock.period_ns(), 16'666'667);
  // No vblank seen yet: nothing to align to.
  EXPECT_EQ(clock.NextAtOrAfter(123), 123);
  clock.Observe(1'000 * kMs, 0);
  EXPECT_EQ(clock.period_ns(), 16'666'667);
  EXPECT_EQ(clock.NextAtOrAfter(1'000 * kMs + 1), 1'000 * kMs + 16'666'667);
}

TEST(VblankClock, ThePeriodComesFromTheVblankCounter) {
  VblankClock clock;
  EXPECT_EQ(clock.period_ns(), 0);
  const int64_t t0 = 5'000 * kMs, period = 16'683'350;  // 59.94 Hz
  clock.Observe(t0, 1000);
  EXPECT_EQ(clock.period_ns(), 0);  // one vblank says nothing
  // Frames shown every 3rd, 1st, 2nd vblank: time over counts, each exact.
  uint64_t msc = 1000;
  int64_t t = t0;
  for (int step : {3, 1, 2, 4, 1}) {
    msc += step;
    t += step * period;
    clock.Observe(t, msc);
  }
  EXPECT_EQ(clock.period_ns(), period);
  EXPECT_EQ(clock.NextAtOrAfter(t - 5), t);  // before the last vblank: that one
  EXPECT_EQ(clock.NextAtOrAfter(t), t);
  EXPECT_EQ(clock.NextAtOrAfter(t + 1), t + period);
  EXPECT_EQ(clock.NextAtOrAfter(t + period), t + period);
  EXPECT_EQ(clock.NextAtOrAfter(t + 5 * period / 2), t + 3 * period);
}

TEST(VblankClock, TheCounterPeriodIsTheMedianOfTheLast32) {
  VblankClock clock;
  uint64_t msc = 1;
  int64_t t = 1'000 * kMs;
  clock.Observe(t, msc);
  // 20 intervals at 20 ms, then 20 at 10 ms: of the last 32, 12 are 20 ms
  // and 20 are 10 ms (all 40 would give a median of 20 ms).
  for (int i = 0; i < 40; ++i) {
    t += (i < 20 ? 20 : 10) * kMs;
    clock.Observe(t, ++msc);
  }
  EXPECT_EQ(clock.period_ns(), 10 * kMs);
}

TEST(VblankClock, WithoutACounterThePeriodIsTheShortestInterval) {
  VblankClock clock;
  const int64_t t0 = 2'000 * kMs;
  clock.Observe(t0);
  EXPECT_EQ(clock.period_ns(), 0);
  EXPECT_EQ(clock.NextAtOrAfter(t0 + 7), t0 + 7);  // no period yet
  clock.Observe(t0 + 50 * kMs);                    // three refreshes of 16.7 ms, missed
  EXPECT_EQ(clock.period_ns(), 50 * kMs);
  clock.Observe(t0 + 67 * kMs);
  clock.Observe(t0 + 100 * kMs);
  EXPECT_EQ(clock.period_ns(), 17 * kMs);
  EXPECT_EQ(clock.NextAtOrAfter(t0 + 101 * kMs), t0 + 117 * kMs);
  // A time that goes backwards or repeats adds no interval.
  clock.Observe(t0 + 100 * kMs);
  EXPECT_EQ(clock.period_ns(), 17 * kMs);
}

}  // namespace
}  // namespace cvbar
