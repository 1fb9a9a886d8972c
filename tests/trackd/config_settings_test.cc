// KEY=VALUE settings over a config (ApplyConfigSettings, cvbar-trackd --set):
// bound through the option tables, read as the file reads a value, refused
// with the file's message naming --set, and all or nothing.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "server/trackd/config.h"

namespace cvbar {
namespace {

// The file's message for `yaml` over the embedded default, without the name.
std::string FileError(const std::string& yaml) {
  Result<DaemonConfig> c = ParseConfig(yaml, "f.yaml");
  return c.ok() ? "OK" : c.status().message().substr(std::string("f.yaml: ").size());
}

std::string SetError(const std::vector<std::string>& settings) {
  DaemonConfig c = DefaultConfig();
  const Status s = ApplyConfigSettings(settings, &c);
  return s.ok() ? "OK" : s.message();
}

TEST(ConfigSettings, SetKeysOfEverySectionThroughTheTables) {
  DaemonConfig c = DefaultConfig();
  const Status s =
      ApplyConfigSettings({"pipeline.motion.delta1=12", "pipeline.colour.grey_world=false",
                           "network.port=7800", "source.v4l2.width=1280", "history_s=3.5",
                           "name=\"lab: north=2\"", "objects.wand.filter.reset_gap_s=0.25"},
                          &c);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(c.tracker.front_end.motion.delta1, 12);
  EXPECT_FALSE(c.tracker.front_end.colour.grey_world);
  EXPECT_EQ(c.network.port, 7800);
  EXPECT_EQ(c.source.v4l2.width, 1280);
  EXPECT_EQ(c.history_s, 3.5);
  EXPECT_EQ(c.name, "lab: north=2");  // YAML, after the first '=': quoted as in the file
  EXPECT_EQ(c.tracker.objects[1].filter.reset_gap_s, 0.25);
  EXPECT_EQ(c.tracker.objects[0].filter.reset_gap_s,
            DefaultConfig().tracker.objects[0].filter.reset_gap_s);
}

TEST(ConfigSettings, LaterSettingsWinAndRelationsAreCheckedAtTheEnd) {
  DaemonConfig c = DefaultConfig();
  // still_y <= history_x: 3 > 2 in between, fine at the end.
  ASSERT_TRUE(ApplyConfigSettings({"pipeline.motion.history_x=2", "pipeline.motion.still_y=2",
                                   "network.port=1", "network.port=2"},
                                  &c)
                  .ok());
  EXPECT_EQ(c.tracker.front_end.motion.still_y, 2);
  EXPECT_EQ(c.network.port, 2);
}

TEST(ConfigSettings, RefusesWithTheFilesMessageNamingSet) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"pipeline.motion.delta1=300"}, "pipeline:\n  motion: {delta1: 300}\n"},
      {{"pipeline.motion.delta1=1.5"}, "pipeline:\n  motion: {delta1: 1.5}\n"},
      {{"network.port=70000"}, "network: {port: 70000}\n"},
      {{"history_s=-1"}, "history_s: -1\n"},
      {{"pipeline.blobs.min_area=900", "pipeline.blobs.max_area=800"},
       "pipeline:\n  blobs: {min_area: 900, max_area: 800}\n"},
      {{"network.bind=10.0.0.1"}, "network: {bind: 10.0.0.1}\n"},
      {{"pipeline.colour.grey_world=maybe"}, "pipeline:\n  colour: {grey_world: maybe}\n"},
  };
  for (const auto& [settings, yaml] : cases) {
    const std::string file = FileError(yaml);
    ASSERT_NE(file, "OK") << yaml;
    EXPECT_EQ(SetError(settings), "--set: " + file) << yaml;
  }
  EXPECT_EQ(SetError({"pipeline.motion.delta1=300"}),
            "--set: pipeline.motion.delta1: must be in [1, 255] grey levels, not 300");
}

TEST(ConfigSettings, UnknownKeysAndMalformedSettingsAreNamed) {
  const std::string hint = " (--set takes the keys of cvbar-trackd --print-config-table)";
  EXPECT_EQ(SetError({"pipeline.motion.delta=3"}),
            "--set: pipeline.motion.delta: unknown field" + hint);
  EXPECT_EQ(SetError({"pipeline.nope.delta1=3"}),
            "--set: pipeline.nope.delta1: unknown field" + hint);
  // Keys without a table row (enumerations, lists) are the file's alone.
  EXPECT_EQ(SetError({"source.kind=v4l2"}), "--set: source.kind: unknown field" + hint);
  EXPECT_EQ(SetError({"source.v4l2.pixel_format=MJPEG"}),
            "--set: source.v4l2.pixel_format: unknown field" + hint);
  EXPECT_EQ(SetError({"objects.nobody.filter.reset_gap_s=1"}),
            "--set: objects.nobody.filter.reset_gap_s: unknown field" + hint);
  EXPECT_EQ(SetError({"history_s"}), "--set: 'history_s': expected KEY=VALUE");
  EXPECT_EQ(SetError({"=3"}), "--set: '=3': expected KEY=VALUE");
  EXPECT_NE(SetError({"history_s=[1,"}).find("--set: history_s: "), std::string::npos);
  EXPECT_EQ(SetError({"name=lab: north"}), "--set: name: expected a string");  // a mapping
}

TEST(ConfigSettings, AFailureLeavesTheConfigAsItWas) {
  DaemonConfig c = DefaultConfig();
  EXPECT_FALSE(ApplyConfigSettings({"network.port=7801", "pipeline.motion.delta1=300"}, &c).ok());
  EXPECT_EQ(c.network.port, 7700);
  // An empty value is an empty YAML value: the key keeps its value, as in the file.
  ASSERT_TRUE(ApplyConfigSettings({"history_s="}, &c).ok());
  EXPECT_EQ(c.history_s, DefaultConfig().history_s);
}

}  // namespace
}  // namespace cvbar
