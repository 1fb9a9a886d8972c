// The load source: paths that are a pure function of (object, time), exact
// derivatives, deadlines on a fixed grid, and the source.* checks.
#include "server/sources/pose_generator.h"

#include <gtest/gtest.h>

#include <thread>

#include "server/base/clock.h"

namespace cvbar {
namespace {

TEST(PoseGenerator, NamesKindsAndDofFollowTheDefaultConfig) {
  PoseGenerator g(4);
  EXPECT_EQ(g.Info(0).name, "head");
  EXPECT_EQ(g.Info(0).dof, 6);
  EXPECT_EQ(g.Info(1).name, "wand");
  EXPECT_EQ(g.Info(1).kind, "point");
  EXPECT_EQ(g.Info(2).name, "object2");
  EXPECT_EQ(g.Info(2).dof, 6);
  EXPECT_EQ(g.Info(3).dof, 3);
}

TEST(PoseGenerator, PathsArePureAndMatchTheDocumentedFormula) {
  PoseGenerator g(8);
  const int64_t t_ns = 123'456'789'012;
  const ObjectPose a = g.Pose(3, t_ns), b = g.Pose(3, t_ns);
  EXPECT_EQ(a.world_from_object.translation, b.world_from_object.translation);
  const double t = t_ns * 1e-9, p = 2 * M_PI * 3 / 8;
  EXPECT_NEAR(a.world_from_object.translation.x(), 0.20 * std::sin(2 * M_PI * 0.25 * t + p), 1e-12);
  EXPECT_NEAR(a.world_from_object.translation.y(), 0.15 * std::sin(2 * M_PI * 0.40 * t + 2 * p),
              1e-12);
  EXPECT_NEAR(a.world_from_object.translation.z(), 0.60 + 0.10 * std::sin(2 * M_PI * 0.15 * t + p),
              1e-12);
  EXPECT_TRUE(a.tracked);
  // Objects differ by their phase.
  EXPECT_GT(
      (g.Pose(0, t_ns).world_from_object.translation - a.world_from_object.translation).norm(),
      1e-3);
}

TEST(PoseGenerator, VelocitiesAreTheDerivativesOfThePath) {
  PoseGenerator g(8);
  const int64_t t = 5'000'000'000, h = 1'000;  // 1 us central difference
  for (int i : {0, 1, 2}) {
    const ObjectPose a = g.Pose(i, t - h), b = g.Pose(i, t + h), o = g.Pose(i, t);
    const Eigen::Vector3d v =
        (b.world_from_object.translation - a.world_from_object.translation) / (2 * h * 1e-9);
    EXPECT_LT((v - o.velocity_in_world).norm(), 1e-6) << i;
    if (o.dof == 6) {
      const Eigen::AngleAxisd d(b.world_from_object.rotation *
                                a.world_from_object.rotation.inverse());
      const Eigen::Vector3d w = d.axis() * d.angle() / (2 * h * 1e-9);
      EXPECT_LT((w - o.angular_velocity_in_world).norm(), 1e-5) << i;
      EXPECT_GT(o.angular_velocity_in_world.norm() + std::abs(o.world_from_object.rotation.y()), 0);
    } else {
      EXPECT_TRUE(o.world_from_object.rotation.isApprox(Eigen::Quaterniond::Identity()));
    }
  }
}

TEST(PoseGeneratorSource, OfflineRunsAVirtualClockAndEnds) {
  PoseGeneratorSource src({.objects = 3, .fps = 2000, .realtime = false, .max_frames = 5});
  EXPECT_EQ(src.Next().status().code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(src.Start().ok());
  for (uint64_t k = 0; k < 5; ++k) {
    Result<FrameSet> set = src.Next();
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    EXPECT_EQ(set->seq, k);
    EXPECT_EQ(set->t_capture_ns, static_cast<int64_t>(k) * 500'000);
    EXPECT_TRUE(set->frames.empty());
    const PoseFrame f = src.Poses(*set);
    ASSERT_EQ(f.objects.size(), 3u);
    EXPECT_EQ(f.objects[2].world_from_object.translation,
              src.generator().Pose(2, set->t_capture_ns).world_from_object.translation);
  }
  EXPECT_EQ(src.Next().status().code(), StatusCode::kOutOfRange);
}

TEST(PoseGeneratorSource, RealtimeDeadlinesLieOnTheGridAndAreNotEarly) {
  PoseGeneratorSource src({.objects = 1, .fps = 2000, .realtime = true});
  ASSERT_TRUE(src.Start().ok());
  Result<FrameSet> first = src.Next();
  ASSERT_TRUE(first.ok());
  for (int k = 0; k < 40; ++k) {
    Result<FrameSet> set = src.Next();
    ASSERT_TRUE(set.ok());
    EXPECT_GE(MonotonicNowNs(), set->t_capture_ns);  // never handed out before its time
    EXPECT_EQ((set->t_capture_ns - first->t_capture_ns) % 500'000, 0);  // no drift off the grid
    EXPECT_GT(set->t_capture_ns, first->t_capture_ns);
  }
}

TEST(PoseGeneratorSource, StopWakesASleepingNext) {
  PoseGeneratorSource src({.objects = 1, .fps = 0.01, .realtime = true});  // next set in 100 s
  ASSERT_TRUE(src.Start().ok());
  ASSERT_TRUE(src.Next().ok());  // deadline 0 is now
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    src.Stop();
  });
  EXPECT_EQ(src.Next().status().code(), StatusCode::kCancelled);
  stopper.join();
}

TEST(PoseGeneratorSource, ConfigChecksNameTheKey) {
  SourceConfig c;
  c.kind = "poses";
  c.objects = 0;
  EXPECT_EQ(c.Check().message(), "source.objects: must be in [1, 1000] objects, not 0");
  c.objects = 8;
  c.fps = 0;
  EXPECT_NE(c.Check().message().find("source.fps"), std::string::npos);
  c.fps = 2000;
  ASSERT_TRUE(c.Check().ok());
  Result<std::unique_ptr<FrameSource>> src = MakeFrameSource(c);
  ASSERT_TRUE(src.ok());
  EXPECT_EQ((*src)->camera_count(), 0);
  EXPECT_NE(dynamic_cast<PoseGeneratorSource*>(src->get()), nullptr);
}

}  // namespace
}  // namespace cvbar
