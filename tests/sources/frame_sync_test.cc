#include "server/sources/frame_sync.h"

#include <gtest/gtest.h>

#include <random>

namespace cvbar {
namespace {

constexpr int64_t kMs = 1'000'000;

CameraFrame At(int64_t t_ns, uint64_t seq = 0) {
  CameraFrame f;
  f.image = cv::Mat(2, 2, CV_8UC3, cv::Scalar(1, 2, 3));
  f.t_capture_ns = t_ns;
  f.seq = seq;
  return f;
}

FrameSyncOptions Options(int cameras = 2) {
  FrameSyncOptions o;
  o.camera_count = cameras;
  o.tolerance_ns = 8 * kMs;
  o.max_wait_ns = 50 * kMs;
  return o;
}

TEST(FrameSynchronizer, PairsFreeRunningCamerasByNearestTime) {
  FrameSynchronizer sync(Options());
  // Camera 1 runs 6 ms behind camera 0 with +-1 ms jitter; 60 Hz.
  std::mt19937 rng(7);
  std::uniform_int_distribution<int64_t> jitter(-kMs, kMs);
  int sets = 0;
  for (int k = 0; k < 100; ++k) {
    const int64_t t0 = k * 16'667'000LL;
    sync.Push(0, At(t0 + jitter(rng), static_cast<uint64_t>(k)));
    sync.Push(1, At(t0 + 6 * kMs + jitter(rng), static_cast<uint64_t>(k)));
    while (auto set = sync.Pop(t0 + 20 * kMs)) {
      ASSERT_TRUE(set->frames[0].ok() && set->frames[1].ok());
      EXPECT_EQ(set->frames[0].seq, set->frames[1].seq);
      EXPECT_LE(std::abs(set->frames[0].t_capture_ns - set->frames[1].t_capture_ns), 8 * kMs);
      EXPECT_EQ(set->t_capture_ns, (set->frames[0].t_capture_ns + set->frames[1].t_capture_ns) / 2);
      EXPECT_EQ(set->seq, static_cast<uint64_t>(sets));
      ++sets;
    }
  }
  EXPECT_EQ(sets, 100);
  EXPECT_EQ(sync.dropped(0) + sync.dropped(1), 0u);
}

TEST(FrameSynchronizer, DropsFramesThatCannotBeMatched) {
  FrameSynchronizer sync(Options());
  // Camera 0 delivered a frame at 0 that camera 1 missed; next pair at 16 ms.
  sync.Push(0, At(0, 0));
  sync.Push(0, At(16 * kMs, 1));
  sync.Push(1, At(17 * kMs, 1));
  auto set = sync.Pop(20 * kMs);
  ASSERT_TRUE(set.has_value());
  EXPECT_EQ(set->frames[0].seq, 1u);
  EXPECT_EQ(set->frames[1].seq, 1u);
  EXPECT_EQ(sync.dropped(0), 1u);
  EXPECT_FALSE(sync.Pop(20 * kMs).has_value());
}

TEST(FrameSynchronizer, TakesTheNearestOfSeveralQueuedFrames) {
  FrameSyncOptions o = Options();
  o.tolerance_ns = 20 * kMs;  // loose: two candidates are within tolerance
  FrameSynchronizer sync(o);
  sync.Push(0, At(0, 0));
  sync.Push(0, At(10 * kMs, 1));
  sync.Push(1, At(9 * kMs, 7));
  auto set = sync.Pop(30 * kMs);
  ASSERT_TRUE(set.has_value());
  EXPECT_EQ(set->frames[0].seq, 1u);  // 10 ms is nearer to 9 ms than 0 ms
  EXPECT_EQ(set->frames[1].seq, 7u);
}

TEST(FrameSynchronizer, WaitsForALateCameraThenGoesOnWithoutIt) {
  FrameSynchronizer sync(Options());
  sync.Push(0, At(100 * kMs, 3));
  EXPECT_FALSE(sync.Pop(120 * kMs).has_value());  // 20 ms old: still waiting
  auto set = sync.Pop(151 * kMs);                 // 51 ms old: give up on camera 1
  ASSERT_TRUE(set.has_value());
  EXPECT_TRUE(set->frames[0].ok());
  EXPECT_FALSE(set->frames[1].ok());
  EXPECT_EQ(set->t_capture_ns, 100 * kMs);
  EXPECT_EQ(sync.missing(1), 1u);
  // The late frame arrives after all: it is too old for the next set.
  sync.Push(0, At(116 * kMs, 4));
  sync.Push(1, At(101 * kMs, 3));
  sync.Push(1, At(117 * kMs, 4));
  set = sync.Pop(130 * kMs);
  ASSERT_TRUE(set.has_value());
  EXPECT_EQ(set->frames[0].seq, 4u);
  EXPECT_EQ(set->frames[1].seq, 4u);
  EXPECT_EQ(sync.dropped(1), 1u);
}

TEST(FrameSynchronizer, DisconnectedCamerasAreNotWaitedFor) {
  FrameSynchronizer sync(Options(3));
  sync.SetConnected(2, false);
  sync.Push(0, At(10 * kMs));
  sync.Push(1, At(11 * kMs));
  auto set = sync.Pop(12 * kMs);  // no waiting for camera 2
  ASSERT_TRUE(set.has_value());
  EXPECT_TRUE(set->frames[0].ok() && set->frames[1].ok());
  EXPECT_FALSE(set->frames[2].ok());
  sync.SetConnected(2, true);
  sync.Push(0, At(27 * kMs));
  sync.Push(1, At(28 * kMs));
  EXPECT_FALSE(sync.Pop(29 * kMs).has_value());  // now camera 2 is waited for
  sync.Push(2, At(26 * kMs));
  set = sync.Pop(29 * kMs);
  ASSERT_TRUE(set.has_value());
  EXPECT_TRUE(set->frames[2].ok());
}

TEST(FrameSynchronizer, BoundsTheQueueAndRejectsTimeGoingBackwards) {
  FrameSyncOptions o = Options();
  o.max_queue = 4;
  FrameSynchronizer sync(o);
  for (int k = 0; k < 10; ++k) sync.Push(0, At(k * kMs));
  EXPECT_EQ(sync.queued(0), 4u);
  EXPECT_EQ(sync.dropped(0), 6u);
  sync.Push(0, At(5 * kMs));  // older than the last pushed
  EXPECT_EQ(sync.dropped(0), 7u);
  EXPECT_EQ(FrameSyncOptions{}.Check().ok(), true);
  FrameSyncOptions bad;
  bad.tolerance_ns = 0;
  EXPECT_EQ(bad.Check().message(), "source.v4l2.pair_tolerance_ms: must be > 0");
}

}  // namespace
}  // namespace cvbar
