// cvbar-render's display options under a real X server (Xvfb), the binary
// run to its end: the presented-frames and latency lines with the --timing
// file behind them (one row per presented frame, stages that add up, the
// same percentiles), direct mode's one-line failure on lavapipe, the
// mailbox and immediate present modes, a bad --present-mode or --timing
// path, and --list-displays. Fails (never skips) without Xvfb or lavapipe.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "client/render/frame_timing.h"
#include "tests/display/xvfb_fixture.h"
#include "tests/render/display_run.h"

namespace cvbar {
namespace {

using testing_util::IntAfter;
using testing_util::Ran;
using testing_util::ReadText;
using testing_util::RunRender;
using testing_util::Scene;
using testing_util::TempDir;
using testing_util::Xvfb;

int Lines(const std::string& text) { return int(std::count(text.begin(), text.end(), '\n')); }

// The rows of a --timing file; fails the test on a malformed one.
std::vector<FrameTimes> ReadTiming(const std::string& path) {
  std::istringstream in(ReadText(path));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line,
            "index,capture_ns,sampled_ns,render_start_ns,render_end_ns,warp_end_ns,shown_ns,"
            "target_ns");
  std::vector<FrameTimes> rows;
  while (std::getline(in, line)) {
    FrameTimes t;
    unsigned long long index = 0;
    long long v[7] = {};
    char extra = 0;
    const int n = std::sscanf(line.c_str(), "%llu,%lld,%lld,%lld,%lld,%lld,%lld,%lld%c", &index,
                              &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &extra);
    EXPECT_EQ(n, 8) << "row " << rows.size() << ": '" << line << "'";
    t.index = index;
    t.capture_ns = v[0];
    t.sampled_ns = v[1];
    t.render_start_ns = v[2];
    t.render_end_ns = v[3];
    t.warp_end_ns = v[4];
    t.shown_ns = v[5];
    t.target_ns = v[6];
    rows.push_back(t);
  }
  return rows;
}

TEST(DisplayApp, TheTimingFileHasOneRowPerPresentedFrameAndItsStagesAddUp) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  const std::string csv = dir.File("times.csv");
  const Ran r = RunRender(Scene(dir, 64, 48) + " --sink display --frames 12 --timing " + csv, dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_NE(r.out.find("render: presented 12 frames (0 skipped by the display, 0 without a shown "
                       "time), refresh 60.00 Hz (virtual: the display has no vblank), late "
                       "latching on\n"),
            std::string::npos)
      << r.out;
  EXPECT_FALSE(std::filesystem::exists(csv + ".tmp"));
  const std::vector<FrameTimes> rows = ReadTiming(csv);
  ASSERT_EQ(rows.size(), 12u);
  LatencyStats stats;
  for (size_t i = 0; i < rows.size(); ++i) {
    const FrameTimes& t = rows[i];
    SCOPED_TRACE("row " + std::to_string(i));
    EXPECT_EQ(t.index, i);
    EXPECT_EQ(t.capture_ns, 0);  // a fixed --head has no capture time
    EXPECT_GT(t.sampled_ns, 0);
    for (int64_t stage : {t.pose_age(), t.submit(), t.render(), t.warp(), t.present()})
      EXPECT_GE(stage, 0);
    EXPECT_EQ(t.pose_age() + t.submit() + t.render() + t.warp() + t.present(),
              t.shown_ns - t.sampled_ns);
    EXPECT_GT(t.render(), 0);
    // No vblank on Xvfb: once the sink knows (no X Present completion for
    // frame 0), each present is held for its virtual vblank.
    if (i > 0) {
      EXPECT_GE(t.shown_ns, t.target_ns);
    }
    if (i > 0) {
      EXPECT_GE(t.sampled_ns, rows[i - 1].shown_ns) << "frames overlap";
    }
    stats.Add(t);
  }
  // The printed latency line is the one of exactly these frames.
  const std::string line = stats.Format("queue-present");
  EXPECT_EQ(line.rfind("render: sample-to-photon p50 ", 0), 0u) << line;
  EXPECT_NE(r.out.find(line), std::string::npos) << "want: " << line << "in:\n" << r.out;
}

TEST(DisplayApp, AnUnwritableTimingFileFailsBeforeRendering) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  const std::string csv = dir.File("no/such/dir/t.csv");
  const Ran r = RunRender(Scene(dir, 64, 48) + " --sink display --frames 2 --timing " + csv, dir);
  EXPECT_EQ(r.rc, 1);
  EXPECT_EQ(r.err, "cvbar-render: " + csv +
                       ": cannot write the frame times (No such file or directory)\n");
  // Without --sink display, an option error (exit 2).
  const Ran png = RunRender(Scene(dir, 64, 48) + " --timing " + dir.File("t.csv"), dir);
  EXPECT_EQ(png.rc, 2);
  EXPECT_EQ(png.err, "cvbar-render: --timing: needs --sink display (see --help)\n");
}

TEST(DisplayApp, DirectModeOnLavapipeFailsInOneLineNamingTheExtension) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  // Without validation, as a user runs it: under CVBAR_VK_VALIDATION the
  // loader adds its own warnings (the ICD has no VK_KHR_display functions).
  const Ran r = RunRender(Scene(dir, 64, 48) + " --sink display --display direct --frames 2", dir,
                          "-u CVBAR_VK_VALIDATION");
  EXPECT_EQ(r.rc, 1);
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_EQ(r.err.rfind("cvbar-render: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find("VK_KHR_display"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'llvmpipe"), std::string::npos) << r.err;  // the device, by name
}

TEST(DisplayApp, MailboxAndImmediateRunAndAnUnknownModeIsAnOptionError) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  const std::string scene = Scene(dir, 64, 48);
  for (const std::string mode : {"mailbox", "immediate"}) {
    SCOPED_TRACE(mode);
    // The info log (stderr, here with stdout) says each swapchain's real mode.
    const testing_util::CommandResult r = testing_util::RunCommand(
        testing_util::Render() + " " + scene + " --sink display --frames 3 --present-mode " + mode);
    ASSERT_EQ(r.exit_code, 0) << r.out;
    EXPECT_NE(r.out.find("output 2 x11 windows (" + mode + ")"), std::string::npos) << r.out;
    EXPECT_EQ(IntAfter(r.out, "render: presented "), 3) << r.out;
    const std::string swapchain = "swapchain 64x48, ";
    int swapchains = 0;
    for (size_t at = r.out.find(swapchain); at != std::string::npos;
         at = r.out.find(swapchain, at + 1)) {
      ++swapchains;
      const std::string rest = r.out.substr(at, r.out.find('\n', at) - at);
      EXPECT_EQ(rest.substr(rest.size() - mode.size()), mode) << rest;
    }
    EXPECT_EQ(swapchains, 2) << r.out;
  }
  const Ran bad = RunRender(scene + " --sink display --present-mode vsync", dir);
  EXPECT_EQ(bad.rc, 2);
  EXPECT_EQ(bad.err,
            "cvbar-render: --present-mode: 'vsync' is not fifo|mailbox|immediate (see --help)\n");
}

TEST(DisplayApp, ListDisplaysShowsXvfbsOutputWithItsSize) {
  Xvfb x({.width = 320, .height = 200});
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  const Ran r = RunRender("--list-displays", dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.out.rfind("x11 " + x.display() + ": 1 RandR outputs\n  screen: 320x200+0+0, ", 0), 0u)
      << r.out;
  EXPECT_NE(r.out.find("\nwayland: $WAYLAND_DISPLAY is not set\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\ndirect, device "), std::string::npos) << r.out;
}

}  // namespace
}  // namespace cvbar
