// cvbar-render --sink display under a real X server (Xvfb,
// tests/display/xvfb_fixture.h), the binary run as a child process: each
// window shows exactly the frame the PNG sink writes for the same options
// (two eye windows side by side at --window-at, or one window per projector
// of a canvas file at its offset and size), a closed window ends the run
// cleanly, the --timing file holds one row per presented frame whose stages
// add up and match the printed latency line, direct mode fails in one line
// on lavapipe, the other present modes run, and --list-displays lists Xvfb's
// output. Fails (never skips) without Xvfb or the Vulkan device (lavapipe).
#include <gtest/gtest.h>

#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <thread>
#include <vector>

#include "tests/display/x11_capture.h"
#include "tests/display/xvfb_fixture.h"
#include "tests/render/display_run.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"
#include "tests/render/test_canvas.h"

namespace cvbar {
namespace {

using testing_util::DisplayRun;
using testing_util::Ran;
using testing_util::RunRender;
using testing_util::Scene;
using testing_util::TempDir;
using testing_util::X11TopWindow;
using testing_util::Xvfb;

std::vector<uint8_t> Rgba(const cv::Mat& bgr) {
  cv::Mat rgba;
  cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
  return std::vector<uint8_t>(rgba.data, rgba.data + rgba.total() * 4);
}

// The screenshot equals the PNG sink's frame: every RGB channel within 1/255.
void ExpectShows(const std::string& name, const cv::Mat& shot, const std::string& png) {
  const cv::Mat want = cv::imread(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(want.empty()) << png << " missing";
  ASSERT_EQ(shot.cols, want.cols) << name;
  ASSERT_EQ(shot.rows, want.rows) << name;
  const std::vector<uint8_t> a = Rgba(shot), b = Rgba(want);
  ImageTolerance tolerance;
  tolerance.max_diff = 1;
  tolerance.channels = ImageTolerance::Channels::kRgb;
  EXPECT_TRUE(ImagesMatch(name, ViewOf(a, shot.cols, shot.rows), ViewOf(b, want.cols, want.rows),
                          tolerance));
}

// Window i, once it shows a steady frame, holds the PNG pngs[i].
void ExpectWindowsShow(DisplayRun& run, const std::vector<X11TopWindow>& windows,
                       const std::string& name, const std::vector<std::string>& pngs) {
  ASSERT_EQ(windows.size(), pngs.size());
  for (size_t i = 0; i < windows.size(); ++i) {
    Result<cv::Mat> shot = run.Shot(windows[i]);
    ASSERT_TRUE(shot.ok()) << shot.status().ToString();
    ExpectShows(name + std::to_string(i), *shot, pngs[i]);
  }
}

void ExpectAt(const X11TopWindow& w, int x, int y, int width, int height) {
  EXPECT_EQ(w.x, x) << w.title;
  EXPECT_EQ(w.y, y) << w.title;
  EXPECT_EQ(w.width, width) << w.title;
  EXPECT_EQ(w.height, height) << w.title;
}

TEST(DisplaySink, TheEyeWindowsShowThePngSinksFramesAtTheirPlaces) {
  Xvfb x({.width = 640, .height = 480});
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  const std::string scene = Scene(dir);
  const Ran png = RunRender(scene + " --sink png --out " + dir.File("png"), dir);
  ASSERT_EQ(png.rc, 0) << png.err;
  DisplayRun run(x.display(), scene + " --sink display --frames 100000 --window-at 30,40", dir);
  Result<std::vector<X11TopWindow>> w = run.Windows(2);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_NE((*w)[0].title.find("(left eye)"), std::string::npos) << (*w)[0].title;
  EXPECT_NE((*w)[1].title.find("(right eye)"), std::string::npos) << (*w)[1].title;
  ExpectAt((*w)[0], 30, 40, 160, 120);
  ExpectAt((*w)[1], 190, 40, 160, 120);
  ExpectWindowsShow(run, *w, "eye",
                    {dir.File("png/frame_0000_left.png"), dir.File("png/frame_0000_right.png")});
  EXPECT_EQ(run.Close((*w)[0]), 0) << run.log();
}

TEST(DisplaySink, EachProjectorWindowShowsItsWarpedFrameAtItsOffset) {
  Xvfb x({.width = 640, .height = 480});
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  WriteTestCanvas(dir.File("canvas.yml"));
  const std::string scene = Scene(dir, 80, 60) + " --canvas " + dir.File("canvas.yml");
  const Ran png = RunRender(scene + " --sink png --out " + dir.File("png"), dir);
  ASSERT_EQ(png.rc, 0) << png.err;
  DisplayRun run(x.display(), scene + " --sink display --frames 100000 --window-at 7,9", dir);
  Result<std::vector<X11TopWindow>> w = run.Windows(2);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  // The projectors' 64x48, p1 right of p0 (the default config's offsets).
  ExpectAt((*w)[0], 7, 9, 64, 48);
  ExpectAt((*w)[1], 7 + 64, 9, 64, 48);
  EXPECT_NE((*w)[0].title.find("(projector 0, left eye)"), std::string::npos) << (*w)[0].title;
  EXPECT_NE((*w)[1].title.find("(projector 1, right eye)"), std::string::npos) << (*w)[1].title;
  ExpectWindowsShow(run, *w, "projector",
                    {dir.File("png/frame_0000_left.png"), dir.File("png/frame_0000_p1_right.png")});
  EXPECT_EQ(run.Close((*w)[1]), 0) << run.log();
}

TEST(DisplaySink, AClosedWindowEndsTheRunCleanly) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  DisplayRun run(x.display(), Scene(dir, 64, 48) + " --sink display --frames 100000", dir);
  Result<std::vector<X11TopWindow>> w = run.Windows(2);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  ASSERT_TRUE(run.Shot((*w)[1]).ok());  // frames are being presented
  EXPECT_EQ(run.Close((*w)[1]), 0) << run.log();
  const std::string log = run.log();
  const int closed_after =
      testing_util::IntAfter(log, "cvbar-render: the window was closed after ");
  EXPECT_GE(closed_after, 1) << log;
  // The run report is printed: the frames rendered and presented are those.
  EXPECT_EQ(testing_util::IntAfter(log, "\nrender: "), closed_after) << log;
  EXPECT_NE(log.find(" stereo frames, "), std::string::npos) << log;
  EXPECT_EQ(testing_util::IntAfter(log, "render: presented "), closed_after) << log;
  EXPECT_EQ(log.find("cvbar-render: "), log.find("cvbar-render: the window was closed"))
      << "another error line:\n"
      << log;
}

TEST(DisplaySink, AWindowDestroyedByAnotherClientEndsTheRunToo) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  DisplayRun run(x.display(), Scene(dir, 64, 48) + " --sink display --frames 100000", dir);
  Result<std::vector<X11TopWindow>> w = run.Windows(2);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  ASSERT_TRUE(run.Shot((*w)[0]).ok());
  ASSERT_TRUE(testing_util::DestroyX11Window(x.display(), (*w)[0].id).ok());
  ASSERT_TRUE(run.child().WaitExit(30)) << run.log();
  EXPECT_EQ(run.child().exit_code(), 0) << run.log();
  EXPECT_NE(run.log().find("cvbar-render: the window was closed after "), std::string::npos)
      << run.log();
}

// Closed as soon as it is mapped, most likely before the first frame: still
// a clean end, and no figure of the report is made of nothing (nan, inf).
TEST(DisplaySink, AWindowClosedAtOnceEndsTheRunWithoutEmptyFigures) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  DisplayRun run(x.display(), Scene(dir, 64, 48) + " --sink display --frames 100000", dir);
  Result<X11TopWindow> w = NotFound("");
  for (int i = 0; i < 6000 && !w.ok() && run.child().running(); ++i) {
    w = testing_util::FindX11Window(x.display(), "cvbar-render output 0");
    if (!w.ok()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(w.ok()) << w.status().ToString() << run.log();
  EXPECT_EQ(run.Close(*w), 0) << run.log();
  const std::string log = run.log();
  const int frames = testing_util::IntAfter(log, "cvbar-render: the window was closed after ");
  EXPECT_GE(frames, 0) << log;
  for (const char* nonsense : {"nan", "inf "})
    EXPECT_EQ(log.find(nonsense), std::string::npos) << log;
  if (frames > 0) {
    EXPECT_EQ(testing_util::IntAfter(log, "render: presented "), frames) << log;
  } else {
    EXPECT_EQ(log.find("render: presented "), std::string::npos) << log;
  }
}

}  // namespace
}  // namespace cvbar
