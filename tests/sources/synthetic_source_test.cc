#include "server/sources/synthetic_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "server/base/clock.h"

namespace cvbar {
namespace {

SourceConfig SyntheticConfig(const std::string& scenario, int64_t frames) {
  SourceConfig c;
  c.kind = "synthetic";
  c.synthetic.scenario = scenario;
  c.synthetic.frame_count = frames;
  return c;
}

TEST(SyntheticSource, VirtualClockStampsFramesAtTheConfiguredRate) {
  SourceConfig config = SyntheticConfig("default", 5);
  config.fps = 50;
  Result<std::unique_ptr<FrameSource>> made = MakeFrameSource(config);
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  FrameSource& source = **made;
  ASSERT_TRUE(source.Start().ok());
  EXPECT_EQ(source.camera_count(), 2);
  for (int k = 0; k < 5; ++k) {
    Result<FrameSet> set = source.Next();
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    EXPECT_EQ(set->seq, static_cast<uint64_t>(k));
    EXPECT_EQ(set->t_capture_ns, k * 20'000'000LL);
    ASSERT_EQ(set->frames.size(), 2u);
    for (const auto& f : set->frames) {
      EXPECT_TRUE(f.ok());
      EXPECT_EQ(f.t_capture_ns, set->t_capture_ns);
      EXPECT_EQ(f.image.type(), CV_8UC3);
    }
  }
  const Result<FrameSet> end = source.Next();
  EXPECT_EQ(end.status().code(), StatusCode::kOutOfRange);
  const auto status = source.camera_status();
  ASSERT_EQ(status.size(), 2u);
  EXPECT_EQ(status[0].name, "left");
  EXPECT_EQ(status[0].frames_delivered, 5u);
  EXPECT_EQ(status[0].frames_dropped, 0u);
  EXPECT_TRUE(status[1].connected);
  ASSERT_TRUE(source.BuiltinRig().has_value());
  EXPECT_EQ(source.BuiltinRig()->cameras.size(), 2u);
  EXPECT_NE(source.Describe().find("virtual"), std::string::npos);
}

TEST(SyntheticSource, SameConfigGivesTheSameBytes) {
  auto run = [] {
    auto s = SyntheticSource::FromConfig(SyntheticConfig("bar_same", 3)).value();
    EXPECT_TRUE(s->Start().ok());
    std::vector<cv::Mat> images;
    for (int k = 0; k < 3; ++k) {
      const FrameSet set = s->Next().value();
      for (const auto& f : set.frames) images.push_back(f.image);
    }
    return images;
  };
  const auto a = run(), b = run();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(cv::norm(a[i], b[i], cv::NORM_INF), 0) << i;
}

TEST(SyntheticSource, GroundTruthMatchesTheRenderedInstant) {
  auto s = SyntheticSource::FromConfig(SyntheticConfig("default", -1)).value();
  ASSERT_TRUE(s->Start().ok());
  FrameSet set;
  for (int k = 0; k < 4; ++k) set = s->Next().value();
  EXPECT_DOUBLE_EQ(s->SceneTime(set), 3.0 / 60.0);
  const GroundTruth gt = s->TruthFor(set);
  const GroundTruth direct = s->synthetic_rig().Truth(3.0 / 60.0);
  ASSERT_EQ(gt.markers.size(), direct.markers.size());
  EXPECT_EQ((gt.markers[0].centre_in_world - direct.markers[0].centre_in_world).norm(), 0.0);
  // And the image is the rig's rendering of that instant with noise seed 3.
  const cv::Mat again = s->synthetic_rig().RenderCamera(0, 3.0 / 60.0, 3);
  EXPECT_EQ(cv::norm(again, set.frames[0].image, cv::NORM_INF), 0);
}

TEST(SyntheticSource, RealTimeStampsAreOnTheFrameGridOfTheMonotonicClock) {
  SyntheticRigOptions ro;
  ro.width = 160;
  ro.height = 120;
  ro.focal_px = 150;
  SyntheticSource::Options o;
  o.fps = 200;
  o.realtime = true;
  o.frame_count = 6;
  SyntheticSource s(SyntheticRig(ro, StaticMarkerScene()), o);
  ASSERT_TRUE(s.Start().ok());
  int64_t first = 0;
  uint64_t first_seq = 0, last_seq = 0;
  for (int k = 0; k < 6; ++k) {
    FrameSet set = s.Next().value();
    EXPECT_LE(set.t_capture_ns, MonotonicNowNs());
    if (k == 0) first = set.t_capture_ns, first_seq = set.seq;
    // On the grid of 5 ms periods; sets may be skipped when the machine is
    // busy, then seq jumps by as many.
    EXPECT_EQ(set.t_capture_ns - first, static_cast<int64_t>(set.seq - first_seq) * 5'000'000);
    EXPECT_NEAR(s.SceneTime(set), set.seq * 0.005, 1e-9);
    last_seq = set.seq;
  }
  const CameraStatus st = s.camera_status()[0];
  EXPECT_EQ(st.frames_delivered, 6u);
  EXPECT_EQ(st.frames_dropped, last_seq + 1 - 6);
}

TEST(SyntheticSource, StopUnblocksAWaitingNext) {
  SyntheticSource::Options o;
  o.fps = 0.2;  // one set every 5 s: Next() would sleep
  o.realtime = true;
  SyntheticSource s(SyntheticRig(SyntheticRigOptions{}, EmptyScene()), o);
  ASSERT_TRUE(s.Start().ok());
  ASSERT_TRUE(s.Next().ok());  // set 0 is due at once
  std::thread stopper([&s] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    s.Stop();
  });
  const Result<FrameSet> r = s.Next();
  stopper.join();
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
}

TEST(SyntheticSource, BadConfigNamesTheField) {
  SourceConfig c = SyntheticConfig("no-such-scene", 1);
  Result<std::unique_ptr<FrameSource>> r = MakeFrameSource(c);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("source.synthetic.scenario"), std::string::npos);
  c = SyntheticConfig("default", 1);
  c.fps = 0;
  EXPECT_EQ(MakeFrameSource(c).status().message(),
            "source.fps: must be > 0 for kind synthetic (0, the file's own rate, is for video)");
  c.fps = 20000;
  EXPECT_EQ(MakeFrameSource(c).status().message(),
            "source.fps: must be in [0, 10000] Hz, not 20000");
  // Counts are bounded before the rig allocates a camera for each.
  c = SyntheticConfig("default", 1);
  c.cameras.clear();
  c.synthetic.cameras = 1 << 30;
  EXPECT_EQ(MakeFrameSource(c).status().message(),
            "source.synthetic.cameras: must be in [1, 16] cameras, not 1073741824");
  // A source built by hand gets the config's ranges.
  SyntheticSource::Options o;
  o.start_time_s = std::nan("");
  EXPECT_EQ(o.Check().message(), "source.synthetic.start_time_s: must be in [0, 1e+06] s, not nan");
  o.start_time_s = 0;
  o.frame_count = -2;
  EXPECT_EQ(o.Check().message(),
            "source.synthetic.frame_count: must be in [-1, 1e+09] sets, not -2");
}

}  // namespace
}  // namespace cvbar
