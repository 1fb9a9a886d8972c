// Run-time tracking parameters: the table (server/trackd/parameters.h) and
// the daemon's SetParameter, applied between frame sets.
#include "server/trackd/parameters.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "server/trackd/config.h"
#include "server/trackd/daemon.h"

namespace cvbar {
namespace {

std::string ValueOf(const std::vector<Parameter>& list, const std::string& key) {
  for (const Parameter& p : list)
    if (p.key == key) return p.value;
  return "<absent>";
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
  DaemonConfig c = DefaultConfig();
  c.network.port = 0;
  c.stats_interval_s = 0;
  Result<std::unique_ptr<Daemon>> d = Daemon::Create(c, RunOptions{});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  Daemon& daemon = **d;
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

}  // namespace
}  // namespace cvbar
