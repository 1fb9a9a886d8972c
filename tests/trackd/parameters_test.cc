// Run-time tracking parameters: the table (server/trackd/parameters.h) and
// the daemon's SetParameter, applied between frame sets.
#include "server/trackd/parameters.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "server/base/log.h"
#include "server/trackd/config.h"
#include "server/trackd/daemon.h"

namespace cvbar {
namespace {

std::string ValueOf(const std::vector<Parameter>& list, const std::string& key) {
  for (const Parameter& p : list)
    if (p.key == key) return p.value;
  return "<absent>";
}

// The embedded default (the synthetic rig) on any free port, no health log.
std::unique_ptr<Daemon> SyntheticDaemon() {
  DaemonConfig c = DefaultConfig();
  c.network.port = 0;
  c.stats_interval_s = 0;
  Result<std::unique_ptr<Daemon>> d = Daemon::Create(c, RunOptions{});
  EXPECT_TRUE(d.ok()) << d.status().ToString();
  return d.ok() ? std::move(d).value() : nullptr;
}

TEST(TrackerParameters, SetsAValueTheConfigChecksAccept) {
  TrackerOptions o = DefaultConfig().tracker;
  Parameter p;
  ASSERT_TRUE(SetTrackerParameter("pipeline.blobs.min_area", "20", &o, &p).ok());
  EXPECT_EQ(o.front_end.blobs.min_area, 20.0);
  EXPECT_EQ(p.value, "20");
  EXPECT_EQ(ValueOf(ListTrackerParameters(o), "pipeline.blobs.min_area"), "20");
  ASSERT_TRUE(SetTrackerParameter("objects.head.filter.kind", "one_euro", &o).ok());
  EXPECT_EQ(o.objects[0].filter.kind, FilterOptions::kOneEuro);
  ASSERT_TRUE(SetTrackerParameter("pipeline.colour.grey_world", "false", &o).ok());
  EXPECT_FALSE(o.front_end.colour.grey_world);
}

TEST(TrackerParameters, RefusesWithTheConfigChecksMessage) {
  TrackerOptions o = DefaultConfig().tracker;
  const TrackerOptions before = o;
  Status s = SetTrackerParameter("pipeline.motion.delta1", "300", &o);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  // The same text the config file gets for delta1: 300.
  Result<DaemonConfig> file = ParseConfig("pipeline: {motion: {delta1: 300}}\n", "trackd.yaml");
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(s.message(), "pipeline.motion.delta1 = '300': " +
                             file.status().message().substr(std::string("trackd.yaml: ").size()));
  EXPECT_EQ(o.front_end.motion.delta1, before.front_end.motion.delta1);  // unchanged

  EXPECT_EQ(SetTrackerParameter("pipeline.blobs.min_area", "abc", &o).message(),
            "pipeline.blobs.min_area = 'abc': expected a number");
  EXPECT_EQ(SetTrackerParameter("pipeline.motion.delta1", "1.5", &o).message(),
            "pipeline.motion.delta1 = '1.5': expected an integer");
  EXPECT_EQ(SetTrackerParameter("pipeline.blobs.min_area", "50000", &o).code(),
            StatusCode::kInvalidArgument);  // above max_area
  Status unknown = SetTrackerParameter("pipeline.nope", "1", &o);
  EXPECT_EQ(unknown.code(), StatusCode::kNotFound);
  EXPECT_EQ(unknown.message(), "no parameter 'pipeline.nope' (cvbar-pose params lists them)");
}

// The synthetic rig tracked live: a min_area no marker reaches empties the
// blob list from the next frame sets on.
TEST(DaemonParameters, AppliedToTrackingAndListed) {
  const std::unique_ptr<Daemon> d = SyntheticDaemon();
  ASSERT_NE(d, nullptr);
  Daemon& daemon = *d;
  std::thread run([&] { EXPECT_TRUE(daemon.Run().ok()); });
  auto wait = [&](auto cond) {
    for (int i = 0; i < 5000 && !cond(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    return cond();
  };
  EXPECT_TRUE(wait([&] { return daemon.GetStats().blobs > 0; }));

  Result<Parameter> bad = daemon.SetParameter("pipeline.blobs.min_roundness", "2");
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("pipeline.blobs.min_roundness"), std::string::npos);

  Result<Parameter> p = daemon.SetParameter("pipeline.blobs.min_area", "40000");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(ValueOf(daemon.ListParameters(), "pipeline.blobs.min_area"), "40000");
  EXPECT_TRUE(wait([&] { return daemon.GetStats().blobs == 0; }));
  ASSERT_TRUE(daemon.SetParameter("pipeline.blobs.min_area", "12").ok());
  EXPECT_TRUE(wait([&] { return daemon.GetStats().blobs > 0; }));
  daemon.Stop();
  run.join();
}

// Issue 16 item 5: a sigma of 1e200 squared is infinite and poisoned every
// pose. Refused by the option table's range, naming the key and the range,
// for SetParameter and for the config file alike.
TEST(TrackerParameters, RefusesValuesOutsideThePhysicalRange) {
  TrackerOptions o = DefaultConfig().tracker;
  const TrackerOptions before = o;
  for (const char* field : {"kalman_measurement_sigma_m", "kalman_orientation_sigma_rad"}) {
    const std::string key = std::string("objects.head.filter.") + field;
    const Status s = SetTrackerParameter(key, "1e200", &o);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << key;
    const std::string unit = std::string(field).back() == 'm' ? " m" : " rad";
    EXPECT_EQ(s.message(), key + " = '1e200': objects[0].filter." + field +
                               ": must be in [1e-06, 1]" + unit + ", not 1e+200");
    // The config file says the same, naming file and field.
    const Result<DaemonConfig> file = ParseConfig(
        std::string(
            "objects:\n"
            "  - {name: head, kind: head, markers: [head.red, head.green, head.blue],\n"
            "     positions: [[-0.07, 0.05, -0.02], [0.07, 0.05, -0.02], [0, 0.09, -0.02]],\n"
            "     filter: {") +
            field + ": 1e200}}\n",
        "trackd.yaml");
    ASSERT_FALSE(file.ok()) << key;
    EXPECT_EQ(file.status().message(), "trackd.yaml: objects[0].filter." + std::string(field) +
                                           ": must be in [1e-06, 1]" + unit + ", not 1e+200");
  }
  EXPECT_EQ(o.objects[0].filter.kalman_measurement_sigma_m,
            before.objects[0].filter.kalman_measurement_sigma_m);
  // Every numeric run-time parameter has a bounded range, shown in its help,
  // and refuses a value just past either end.
  for (const Parameter& p : ListTrackerParameters(o)) {
    if (p.value == "true" || p.value == "false" || p.key.ends_with(".kind")) continue;
    EXPECT_NE(p.help.find(']'), std::string::npos) << p.key << ": " << p.help;
    EXPECT_FALSE(SetTrackerParameter(p.key, "1e200", &o).ok()) << p.key;
    EXPECT_FALSE(SetTrackerParameter(p.key, "-1e200", &o).ok()) << p.key;
  }
  // A file-only option is bounded too.
  const Result<DaemonConfig> psd =
      ParseConfig("pipeline: {triangulation: {min_depth_m: 1e300}}\n", "t.yaml");
  ASSERT_FALSE(psd.ok());
  EXPECT_EQ(psd.status().message(),
            "t.yaml: pipeline.triangulation.min_depth_m: must be in [0, 100] m, not 1e+300");
}

TEST(TrackerParameters, EveryDefaultIsInsideItsRange) {
  EXPECT_TRUE(CheckTrackerRanges(DefaultConfig().tracker).ok());
  EXPECT_TRUE(CheckTrackerRanges(TrackerOptions{}).ok());
  TrackerOptions o;
  o.objects.push_back(ObjectSpec{});
  EXPECT_TRUE(CheckTrackerRanges(o).ok());  // FilterOptions' own defaults
}

// Discards log lines for the scope (SetParameter logs every change).
struct QuietLog {
  QuietLog() {
    SetLogSinkForTest([](LogLevel, const std::string&, const std::string&) {});
  }
  ~QuietLog() { SetLogSinkForTest({}); }
};

// Issue 16 item 12: every change waited in a list until the tracking thread
// ran, so a stalled tracking thread let SetParameter grow the daemon's memory
// without bound. What waits now is one snapshot: memory stays flat, and the
// last value is the one applied.
TEST(DaemonParameters, ChangesWhileStalledKeepMemoryFlatAndTheLastWins) {
  const std::unique_ptr<Daemon> d = SyntheticDaemon();
  ASSERT_NE(d, nullptr);
  Daemon& daemon = *d;
  {
    QuietLog quiet;
    // Not running: the tracking thread applies nothing meanwhile.
    ASSERT_TRUE(daemon.SetParameter("pipeline.blobs.min_area", "12").ok());
    // Heap in use, mmapped blocks (large vectors) included.
    auto in_use = [] { return mallinfo2().uordblks + mallinfo2().hblkhd; };
    const size_t before = in_use();
    for (int i = 0; i < 20000; ++i)
      ASSERT_TRUE(daemon.SetParameter("pipeline.blobs.min_area", i % 2 ? "40000" : "12").ok());
    const size_t after = in_use();
    // The old queue held 20000 (key, value) pairs: about 2 MB.
    EXPECT_LT(after > before ? after - before : 0, size_t{256} << 10);
  }
  EXPECT_EQ(ValueOf(daemon.ListParameters(), "pipeline.blobs.min_area"), "40000");
  std::thread run([&] { EXPECT_TRUE(daemon.Run().ok()); });
  for (int i = 0; i < 5000 && daemon.GetStats().frames < 10; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  const DaemonStats stats = daemon.GetStats();
  EXPECT_GE(stats.frames, 10u);
  EXPECT_EQ(stats.blobs, 0);  // min_area 40000 in force from the first frame set
  daemon.Stop();
  run.join();
}

// The network thread's SetParameter and Teach used to read tracker_ while the
// tracking thread replaced it (a data race ThreadSanitizer reports on the old
// code); run under CVBAR_TSAN this test must stay silent. Calls come in bursts
// with nothing between them that synchronises with the tracking thread
// (GetStats and Teach do), so that a rebuild can land between two reads.
TEST(DaemonParameters, SetAndTeachWhileTheTrackerIsRebuilt) {
  const std::unique_ptr<Daemon> d = SyntheticDaemon();
  ASSERT_NE(d, nullptr);
  Daemon& daemon = *d;
  QuietLog quiet;
  std::thread run([&] { EXPECT_TRUE(daemon.Run().ok()); });
  for (int i = 0; i < 5000 && daemon.GetStats().frames < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  const uint64_t start = daemon.GetStats().frames;
  std::atomic<int> answered{0};
  int teaches = 0;
  // Until the tracker was rebuilt a few times (one rebuild per frame set).
  for (int burst = 0; burst < 20000 && daemon.GetStats().frames < start + 5; ++burst) {
    for (int i = 0; i < 50; ++i) {
      ASSERT_TRUE(daemon.SetParameter("pipeline.front_end.window_px", i % 2 ? "41" : "40").ok());
      if (i == 49) {
        ++teaches;
        daemon.Teach(TeachRequest{.marker = "no.such.marker"}, [&](Result<TeachResult> r) {
          EXPECT_FALSE(r.ok());
          ++answered;
        });
      }
    }
  }
  EXPECT_GE(daemon.GetStats().frames, start + 5);
  daemon.Stop();
  run.join();
  EXPECT_EQ(answered.load(), teaches);  // answered or cancelled, none lost
}

}  // namespace
}  // namespace cvbar
