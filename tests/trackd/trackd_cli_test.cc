// cvbar-trackd's command line, run in-process: help, usage errors and the
// overrides that are checked before the daemon starts.
#include "server/trackd/trackd_cli.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <string>
#include <vector>

#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

struct Outcome {
  int exit_code;
  std::string out, err;
};

Outcome Trackd(std::vector<std::string> args) {
  args.insert(args.begin(), "cvbar-trackd");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  Outcome r;
  r.exit_code = TrackdMain(static_cast<int>(argv.size()), argv.data());
  r.out = testing::internal::GetCapturedStdout();
  r.err = testing::internal::GetCapturedStderr();
  return r;
}

TEST(TrackdCli, HelpListsEveryFlagAndExitsZero) {
  Outcome r = Trackd({"--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.err, "");
  EXPECT_EQ(r.out.rfind("usage: cvbar-trackd [options]\n", 0), 0u) << r.out;
  for (const char* flag :
       {"--config FILE", "--bind ADDR", "--port N", "--token-file FILE", "--offline",
        "--dump-poses OUT.jsonl", "--record FILE", "--replay FILE", "--frames N",
        "--stats-interval S", "--log-level SPEC", "--print-config", "--print-config-table",
        "--check-config", "--set KEY=VALUE", "-h, --help"})
    EXPECT_NE(r.out.find(flag), std::string::npos) << flag;
}

TEST(TrackdCli, PrintConfigPrintsTheDefaultInEffect) {
  Outcome r = Trackd({"--print-config"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.err, "");
  EXPECT_EQ(r.out, ConfigYaml(DefaultConfig()));
}

// --print-config prints the file merged over the default, with --set and the
// flags over it, as a file that --config reads back to the same.
TEST(TrackdCli, PrintConfigPrintsTheFileAndTheFlagsOverItAsAFileItReadsBack) {
  testing_util::TempDir dir;
  const std::string path = dir / "trackd.yaml";
  std::ofstream(path) << "canvas: {width_m: 1.5}\npipeline:\n  motion: {delta1: 14}\n";
  Outcome r = Trackd({"--print-config", "--config", path, "--set", "pipeline.motion.delta2=30",
                      "--set", "history_s=4", "--port", "7801"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  Result<DaemonConfig> printed = ParseConfig(r.out, "printed.yaml");
  ASSERT_TRUE(printed.ok()) << printed.status().ToString();
  EXPECT_EQ(printed->canvas.width_m, 1.5);
  EXPECT_EQ(printed->tracker.front_end.motion.delta1, 14);
  EXPECT_EQ(printed->tracker.front_end.motion.delta2, 30);
  EXPECT_EQ(printed->history_s, 4);
  EXPECT_EQ(printed->network.port, 7801);
  EXPECT_EQ(printed->canvas.height_m, DefaultConfig().canvas.height_m);  // the default's
  const std::string again = dir / "printed.yaml";
  std::ofstream(again) << r.out;
  Outcome twice = Trackd({"--print-config", "--config", again});
  ASSERT_EQ(twice.exit_code, 0) << twice.err;
  EXPECT_EQ(twice.out, r.out);
}

TEST(TrackdCli, SetOverridesTheConfigFileThroughItsChecks) {
  testing_util::TempDir dir;
  const std::string path = dir / "trackd.yaml";
  std::ofstream(path) << "pipeline:\n  colour: {max_gain: 3}\n";
  Outcome ok = Trackd({"--check-config", "--config", path, "--port", "0", "--set",
                       "pipeline.colour.max_gain=4", "--print-config"});
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_NE(ok.out.find("max_gain: 4\n"), std::string::npos) << ok.out;
  // A bad range or key is a usage error with the file's message, naming --set.
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--set", "pipeline.colour.max_gain=9"},
       "cvbar-trackd: --set: pipeline.colour.max_gain: must be in [1, 8], not 9 (see --help)\n"},
      {{"--set", "pipeline.colour.min_saturation=40"},
       "cvbar-trackd: --set: pipeline.colour.min_saturation: unknown field (--set takes the keys "
       "of cvbar-trackd --print-config-table) (see --help)\n"},
      {{"--set", "network.port"},
       "cvbar-trackd: --set: 'network.port': expected KEY=VALUE (see --help)\n"},
      {{"--set", "history_s=1", "--set", "history_s=700"},
       "cvbar-trackd: --set: history_s: must be in (0, 600] s, not 700 (see --help)\n"},
  };
  for (const auto& [args, want] : cases) {
    std::vector<std::string> all = {"--check-config", "--config", path};
    all.insert(all.end(), args.begin(), args.end());
    Outcome r = Trackd(all);
    EXPECT_EQ(r.exit_code, 2) << want;
    EXPECT_EQ(r.err, want);
    EXPECT_EQ(r.out, "");
  }
}

TEST(TrackdCli, PrintConfigTablePrintsTheGeneratedTable) {
  Outcome r = Trackd({"--print-config-table"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.err, "");
  EXPECT_EQ(r.out, ConfigTableMarkdown());
}

TEST(TrackdCli, UsageErrorsAreOneLineAndExitTwo) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--frobnicate"}, "cvbar-trackd: --frobnicate: unknown option (see --help)\n"},
      {{"--offline", "--frames"}, "cvbar-trackd: --frames: needs a value (see --help)\n"},
      {{"--port", "--offline"}, "cvbar-trackd: --port: needs a value (see --help)\n"},
      {{"--port", "http"}, "cvbar-trackd: --port: 'http' is not an integer (see --help)\n"},
      {{"--offline=yes"}, "cvbar-trackd: --offline: takes no value (see --help)\n"},
      {{"--frames", "-3"}, "cvbar-trackd: --frames: must be >= 0 (see --help)\n"},
      {{"--stats-interval", "-1"},
       "cvbar-trackd: --stats-interval: stats_interval_s: must be in [0, 86400] s, not -1 (see "
       "--help)\n"},
      // The config file's range, for the flag too (it took 1e300 and ran).
      {{"--stats-interval", "1e300", "--offline", "--frames", "1"},
       "cvbar-trackd: --stats-interval: stats_interval_s: must be in [0, 86400] s, not 1e+300 "
       "(see --help)\n"},
      {{"config.yaml"}, "cvbar-trackd: unexpected argument 'config.yaml' (see --help)\n"},
      {{"--port", "1", "--port", "2"}, "cvbar-trackd: --port: given more than once (see --help)\n"},
  };
  for (const auto& [args, want] : cases) {
    Outcome r = Trackd(args);
    EXPECT_EQ(r.exit_code, 2) << want;
    EXPECT_EQ(r.err, want);
    EXPECT_EQ(r.out, "");
  }
  // The range check is the config's own, named by the flags that set it.
  Outcome r = Trackd({"--port", "70000"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("cvbar-trackd: --bind/--port/--token-file: ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  // A non-loopback bind without tokens names the missing option.
  Outcome open = Trackd({"--bind", "0.0.0.0", "--port", "0", "--offline"});
  EXPECT_EQ(open.exit_code, 2);
  EXPECT_NE(open.err.find("network.token_file: required"), std::string::npos) << open.err;
}

// --config /dev/zero (size 0, never ends) used to be read until memory ran
// out; it stops at the config limit with one line.
TEST(TrackdCli, AnEndlessConfigIsRefusedAtTheLimit) {
  Outcome r = Trackd({"--config", "/dev/zero", "--offline"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("/dev/zero: larger than 4194304 bytes"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST(TrackdCli, AMissingConfigIsARuntimeFailure) {
  Outcome r = Trackd({"--config", "/nonexistent/trackd.yaml", "--offline"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("/nonexistent/trackd.yaml"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

// --check-config builds the pipeline without starting it: it passes while
// another socket holds the port it would serve on.
TEST(TrackdCli, CheckConfigPrintsOneLineAndStartsNothing) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&addr), len), 0);
  ASSERT_EQ(listen(fd, 1), 0);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const std::string port = std::to_string(ntohs(addr.sin_port));
  Outcome r = Trackd({"--check-config", "--port", port});
  close(fd);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("cvbar-trackd: <embedded default>: ok: source synthetic, ", 0), 0u)
      << r.out;
  EXPECT_NE(r.out.find("would serve 127.0.0.1:" + port + "\n"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_EQ(r.err.find("frame sets"), std::string::npos) << r.err;  // Run() never ran
}

TEST(TrackdCli, CheckConfigFailsOnABadFileWithOneLine) {
  testing_util::TempDir dir;
  const std::string path = dir.File("trackd.yaml");
  // What Create checks beyond the parser: the calibration file must exist.
  std::string yaml = EmbeddedDefaultConfigYaml();
  const std::string key = "calibration: \"\"";
  ASSERT_NE(yaml.find(key), std::string::npos);
  yaml.replace(yaml.find(key), key.size(), "calibration: missing_rig.yaml");
  std::ofstream(path) << yaml;
  Outcome r = Trackd({"--check-config", "--config", path});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "");
  EXPECT_NE(r.err.find("missing_rig.yaml"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
}  // namespace cvbar
