// HealthSink: the running figures (frames, rate over 1 s windows, smoothed
// capture -> publish latency, the pipeline's cost, per-camera counts) and the
// health line every interval; odd input (a clock that steps back, stats
// lists of different lengths) leaves it running with sane figures.
#include "server/trackd/health_sink.h"

#include <gtest/gtest.h>

#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include "server/base/log.h"
#include "tests/trackd/sink_frames.h"

namespace cvbar {
namespace {

using testing_util::SinkFrames;

// The health lines logged while it lives.
class LogCapture {
 public:
  LogCapture() {
    EXPECT_TRUE(SetLogSpec("info"));
    SetLogSinkForTest([this](LogLevel, const std::string& module, const std::string& message) {
      std::lock_guard<std::mutex> lock(mu_);
      if (module == "trackd") lines_.push_back(message);
    });
  }
  ~LogCapture() { SetLogSinkForTest({}); }
  std::vector<std::string> lines() const {
    std::lock_guard<std::mutex> lock(mu_);
    return lines_;
  }

 private:
  mutable std::mutex mu_;
  std::vector<std::string> lines_;
};

DaemonStats Canned() {
  DaemonStats s;
  s.rate_hz = 59.9;
  s.latency_ms = 5.25;
  s.pipeline.total_ms = 0.512;
  s.server.clients = 2;
  return s;
}

TEST(HealthSink, CountsFramesRateLatencyAndThePipelinesCost) {
  HealthSink sink({.interval_s = 0}, Canned);
  for (uint64_t seq = 0; seq <= 120; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  EXPECT_EQ(sink.frames(), 121u);
  DaemonStats s;
  sink.Fill(&s);
  EXPECT_EQ(s.frames, 121u);
  // The second 1 s window (the first counts its opening set too): 60 sets
  // in 60 periods of 1/60 s.
  EXPECT_NEAR(s.rate_hz, 60.0, 1e-3);
  EXPECT_NEAR(s.latency_ms, 5.0, 1e-9);   // constant, so the smoothing keeps it
  EXPECT_EQ(s.pipeline.total_ms, 121.0);  // the latest set's (SinkFrames: 1 + seq)
  EXPECT_EQ(s.pipeline.motion_ms, 0.1);
  EXPECT_EQ(s.blobs, 6);
  EXPECT_EQ(s.points, 4);
  EXPECT_EQ(s.reprojection_rms_px, 0.25);
  ASSERT_EQ(s.cameras.size(), 2u);
  EXPECT_EQ(s.cameras[1].frames_missing, 2u);
  EXPECT_EQ(s.cameras[0].frames_bad_size, 1u);
}

TEST(HealthSink, AnOfflineClockIsNoLatency) {
  HealthSink sink({.interval_s = 0, .capture_clock_is_local = false}, Canned);
  ASSERT_TRUE(sink.Push(SinkFrames(0).output()).ok());
  DaemonStats s;
  sink.Fill(&s);
  EXPECT_EQ(s.latency_ms, 0.0);
}

TEST(HealthSink, LogsAHealthLineEveryInterval) {
  LogCapture log;
  int asked = 0;
  HealthSink sink({.interval_s = 1.0}, [&asked] {
    ++asked;
    return Canned();
  });
  // 3.5 s of frame sets: a line at 1 s, 2 s and 3 s after the first.
  for (uint64_t seq = 0; seq < 210; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  const std::vector<std::string> lines = log.lines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(asked, 3);
  EXPECT_EQ(lines[0],
            "59.9 frame sets/s, pipeline 0.512 ms (motion 0.000 colour 0.000 blobs 0.000), "
            "latency 5.25 ms, reprojection 0.000 px, 2 clients");
}

TEST(HealthSink, NoLinesWithoutAnInterval) {
  LogCapture log;
  HealthSink sink({.interval_s = 0}, [] {
    ADD_FAILURE() << "asked for the figures without a line to log";
    return DaemonStats{};
  });
  for (uint64_t seq = 0; seq < 400; ++seq) ASSERT_TRUE(sink.Push(SinkFrames(seq).output()).ok());
  EXPECT_TRUE(log.lines().empty());
}

TEST(HealthSink, OddInputKeepsItRunningWithSaneFigures) {
  HealthSink sink({.interval_s = 0}, Canned);
  ASSERT_TRUE(sink.Push(SinkFrames(100).output()).ok());
  // The clock steps back by a minute, publish before capture, and the stats
  // lists disagree in length with each other and with the figures' cameras.
  SinkFrames back(5);
  back.poses.t_publish_ns = back.poses.t_capture_ns - 60 * 1'000'000'000LL;
  back.stats.camera_missing_frames = {1};
  back.stats.camera_bad_size_frames = {1, 2, 3};
  ASSERT_TRUE(sink.Push(back.output()).ok());
  DaemonStats s;
  s.cameras.resize(4);
  s.cameras[3].frames_missing = 9;
  sink.Fill(&s);
  EXPECT_EQ(s.frames, 2u);
  EXPECT_TRUE(std::isfinite(s.rate_hz));
  EXPECT_TRUE(std::isfinite(s.latency_ms));
  ASSERT_EQ(s.cameras.size(), 4u);  // never shrunk
  EXPECT_EQ(s.cameras[0].frames_missing, 1u);
  EXPECT_EQ(s.cameras[2].frames_bad_size, 3u);
  EXPECT_EQ(s.cameras[3].frames_missing, 9u);  // not the sink's to touch
  // And it goes on counting.
  ASSERT_TRUE(sink.Push(SinkFrames(101).output()).ok());
  EXPECT_EQ(sink.frames(), 3u);
}

}  // namespace
}  // namespace cvbar
