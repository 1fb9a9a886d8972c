// cvbar-calib run in-process: subcommand dispatch, usage errors, and a
// synthetic export checked back with check-rig.
#include "calib/calib_cli.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "tests/temp_dir.h"

namespace cvbar {
namespace {

struct Outcome {
  int exit_code;
  std::string out, err;
};

Outcome Calib(std::vector<std::string> args) {
  args.insert(args.begin(), "cvbar-calib");
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  Outcome r;
  r.exit_code = CalibMain(static_cast<int>(argv.size()), argv.data());
  r.out = testing::internal::GetCapturedStdout();
  r.err = testing::internal::GetCapturedStderr();
  return r;
}

using cvbar::testing_util::TempDir;

TEST(CalibCli, HelpListsTheCommandsAndExitsZero) {
  Outcome r = Calib({"--help"});
  EXPECT_EQ(r.exit_code, 0);
  for (const char* text :
       {"usage: cvbar-calib COMMAND", "synthetic", "--out DIR", "--scenario NAME", "--frames N",
        "--fps F", "check-rig FILE", "stereo", "--left GLOB", "--rig-out FILE", "rig",
        "--images DIR", "--no-warp", "canvas"})
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  EXPECT_EQ(Calib({"check-rig", "--help"}).exit_code, 0);
}

TEST(CalibCli, UsageErrorsAreOneLineAndExitTwo) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{}, "cvbar-calib: missing command (see --help)\n"},
      {{"calibrate"}, "cvbar-calib: 'calibrate': unknown command (see --help)\n"},
      {{"synthetic"}, "cvbar-calib: --out: required by 'synthetic' (see --help)\n"},
      {{"synthetic", "--out", "x", "--frames", "many"},
       "cvbar-calib: --frames: 'many' is not an integer (see --help)\n"},
      {{"synthetic", "--out", "x", "--frames", "0"},
       "cvbar-calib: --frames: must be in [1, 100000] (see --help)\n"},
      {{"synthetic", "--out", "x", "--frobnicate"},
       "cvbar-calib: --frobnicate: unknown option (see --help)\n"},
      {{"check-rig", "--out", "x"},
       "cvbar-calib: --out: not an option of 'check-rig' (see --help)\n"},
      {{"check-rig"}, "cvbar-calib: check-rig: missing FILE (see --help)\n"},
      {{"stereo", "--right", "r/*.png", "--out", "s.yml"},
       "cvbar-calib: --left: required by 'stereo' (see --help)\n"},
      {{"stereo", "--left", "l", "--right", "r", "--out", "s.yml", "--model", "rational8",
        "--rig-out", "rig.yaml"},
       "cvbar-calib: --rig-out: a rig file holds the 5-coefficient model only (--model 5) (see "
       "--help)\n"},
      {{"check-rig", "a.yaml", "b.yaml"},
       "cvbar-calib: check-rig: unexpected argument 'b.yaml' (see --help)\n"},
  };
  for (const auto& [args, want] : cases) {
    Outcome r = Calib(args);
    EXPECT_EQ(r.exit_code, 2) << want;
    EXPECT_EQ(r.err, want);
    EXPECT_EQ(r.out, "");
  }
}

TEST(CalibCli, SyntheticExportThenCheckRig) {
  TempDir dir;
  Outcome exp = Calib({"synthetic", "--frames", "2", "--out", dir.path()});
  ASSERT_EQ(exp.exit_code, 0) << exp.err;
  EXPECT_NE(exp.out.find("cvbar-calib: wrote 2 frames to " + dir.path()), std::string::npos);
  Outcome check = Calib({"check-rig", dir.path() + "/rig.yaml"});
  ASSERT_EQ(check.exit_code, 0) << check.err;
  EXPECT_NE(check.out.find("f="), std::string::npos) << check.out;
  EXPECT_NE(check.out.find("baseline "), std::string::npos) << check.out;

  Outcome missing = Calib({"check-rig", dir.path() + "/none.yaml"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("none.yaml"), std::string::npos) << missing.err;
  EXPECT_EQ(std::count(missing.err.begin(), missing.err.end(), '\n'), 1) << missing.err;
}

}  // namespace
}  // namespace cvbar
