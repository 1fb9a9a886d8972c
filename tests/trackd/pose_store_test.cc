// PoseStore: the newest pose of each object and, by capture time, its
// history; "not yet seen" and "no such object" told apart; a time past the
// history's reach, or a repeated frame, is an answer, not a crash.
#include "server/trackd/pose_store.h"

#include <gtest/gtest.h>

#include "tests/trackd/sink_frames.h"

namespace cvbar {
namespace {

using testing_util::kSinkFramePeriodNs;
using testing_util::SinkFrames;

TEST(PoseStore, AnswersTheNewestPoseAndTellsUnseenFromUnknown) {
  PoseStore store({}, {"head", "wand", "tool"});
  EXPECT_EQ(store.GetPose("head", {}).status().code(), StatusCode::kUnavailable);
  ASSERT_TRUE(store.Push(SinkFrames(0).output()).ok());
  ASSERT_TRUE(store.Push(SinkFrames(1).output()).ok());
  Result<ObjectPose> head = store.GetPose("head", {});
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  EXPECT_NEAR(head->world_from_object.translation.x(), 0.001, 1e-15);
  EXPECT_TRUE(head->tracked);
  const Status tool = store.GetPose("tool", {}).status();
  EXPECT_EQ(tool.code(), StatusCode::kUnavailable);
  EXPECT_EQ(tool.message(), "object 'tool' has no pose yet");
  const Status nope = store.GetPose("nope", {}).status();
  EXPECT_EQ(nope.code(), StatusCode::kNotFound);
  EXPECT_EQ(nope.message(), "no object named 'nope'");
  const std::vector<ObjectStats> stats = store.ObjectStatsNow();
  ASSERT_EQ(stats.size(), 2u);
  EXPECT_EQ(stats[1].name, "wand");
  EXPECT_FALSE(stats[1].tracked);
  EXPECT_EQ(stats[1].stale_age_s, 0.25);
}

TEST(PoseStore, InterpolatesAndPredictsByCaptureTime) {
  PoseStore store({.history_capacity = 16, .max_extrapolation_s = 0.1}, {"head", "wand"});
  for (uint64_t seq = 0; seq < 4; ++seq) ASSERT_TRUE(store.Push(SinkFrames(seq).output()).ok());
  const int64_t t1 = SinkFrames(1).poses.t_capture_ns;
  Result<ObjectPose> mid = store.GetPose("head", t1 + kSinkFramePeriodNs / 2);
  ASSERT_TRUE(mid.ok()) << mid.status().ToString();
  EXPECT_NEAR(mid->world_from_object.translation.x(), 0.0015, 1e-6);
  EXPECT_TRUE(mid->tracked);
  const int64_t newest = SinkFrames(3).poses.t_capture_ns;
  Result<ObjectPose> ahead = store.GetPose("head", newest + 50'000'000);  // 50 ms ahead
  ASSERT_TRUE(ahead.ok()) << ahead.status().ToString();
  EXPECT_FALSE(ahead->tracked);  // a prediction
  EXPECT_NEAR(ahead->stale_age_s, 0.05, 1e-9);
  // Past the extrapolation limit: refused, naming the object.
  const Status far = store.GetPose("head", newest + 1'000'000'000).status();
  EXPECT_FALSE(far.ok());
  EXPECT_EQ(far.message().rfind("object 'head': ", 0), 0u) << far.message();
  // The wand was never measured (stale in every frame): no history to ask.
  EXPECT_EQ(store.GetPose("wand", newest).status().code(), StatusCode::kUnavailable);
}

TEST(PoseStore, ARepeatedOrOlderFrameKeepsItRunning) {
  PoseStore store({}, {"head", "wand"});
  ASSERT_TRUE(store.Push(SinkFrames(5).output()).ok());
  ASSERT_TRUE(store.Push(SinkFrames(5).output()).ok());  // the same capture time
  ASSERT_TRUE(store.Push(SinkFrames(2).output()).ok());  // older
  Result<ObjectPose> head = store.GetPose("head", {});
  ASSERT_TRUE(head.ok());
  EXPECT_NEAR(head->world_from_object.translation.x(), 0.002, 1e-15);  // the newest pushed
  EXPECT_TRUE(store.GetPose("head", SinkFrames(5).poses.t_capture_ns).ok());
}

}  // namespace
}  // namespace cvbar
