// cvbar-x11-shot: saves a PNG of what an X server shows -- the whole root
// window, or the first mapped top-level window whose title contains a
// substring -- for scripts/demo and by hand. A test tool (tests/display,
// x11_capture.h): built into build/bin, never installed.
//
//   cvbar-x11-shot --display :77 --title "output 0" --out shot.png
//   cvbar-x11-shot --list              # the top-level windows, one a line
//   cvbar-x11-shot --title "output 1" --wait 60 --drawn --screen --out screen.png
//       # the whole screen, once the window shows something other than black
//
// Exit 0 with the PNG written (atomically), 1 on a runtime failure (no
// server, no such window within --wait, unwritable file), one line on
// stderr; 2 on a bad option.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>

#include "server/base/cli.h"
#include "tests/display/x11_capture.h"

namespace {

using namespace cvbar;
using namespace cvbar::testing_util;

struct ShotOptions {
  std::string display;  // "" = $DISPLAY
  std::string title;    // "" = the root window
  std::string out = "shot.png";
  double wait_s = 0;    // wait this long for the titled window to appear (and be drawn)
  bool drawn = false;   // wait until the titled window is not all black
  bool screen = false;  // capture the whole root window once the titled one is there
  bool list = false;
};

int Fail(const Status& s) {
  std::fprintf(stderr, "cvbar-x11-shot: %s\n", s.message().c_str());
  return 1;
}

int Run(const ShotOptions& o) {
  if (o.list) {
    Result<std::vector<X11TopWindow>> windows = ListX11Windows(o.display);
    if (!windows.ok()) return Fail(windows.status());
    for (const X11TopWindow& w : *windows)
      std::printf("0x%08x %dx%d+%d+%d %s '%s'\n", w.id, w.width, w.height, w.x, w.y,
                  w.mapped ? "mapped" : "unmapped", w.title.c_str());
    return 0;
  }
  uint32_t id = 0;
  if (!o.title.empty()) {
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(o.wait_s);
    Result<X11TopWindow> w = FindX11Window(o.display, o.title);
    while (!w.ok() && w.status().code() == StatusCode::kNotFound &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      w = FindX11Window(o.display, o.title);
    }
    if (!w.ok()) return Fail(w.status());
    id = w->id;
    while (o.drawn) {
      Result<cv::Mat> shot = CaptureX11Window(o.display, id);
      if (!shot.ok()) return Fail(shot.status());
      if (cv::countNonZero(shot->reshape(1)) > 0) break;
      if (std::chrono::steady_clock::now() >= deadline)
        return Fail(Unavailable("window '" + w->title + "' stayed black for " +
                                std::to_string(o.wait_s) + " s"));
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (o.screen) id = 0;
  }
  Result<cv::Mat> bgr = CaptureX11Window(o.display, id);
  if (!bgr.ok()) return Fail(bgr.status());
  const std::string tmp = o.out + ".tmp" + std::to_string(getpid()) + ".png";
  bool written = false;
  try {  // OpenCV reports a failed encode by exception: kept inside this main
    written = cv::imwrite(tmp, *bgr);
  } catch (const cv::Exception&) {
  }
  std::error_code ec;
  if (written) std::filesystem::rename(tmp, o.out, ec);
  if (!written || ec) {
    std::filesystem::remove(tmp, ec);
    return Fail(Unavailable(o.out + ": cannot write the PNG"));
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  ShotOptions o;
  cli::CommandLine cl("cvbar-x11-shot",
                      "Saves a PNG of an X screen or of one window (a test tool).");
  cl.options()
      .Value("display", &o.display, "NAME", "X display such as :77 (default $DISPLAY)")
      .Value("title", &o.title, "TEXT",
             "the first mapped top-level window whose title contains TEXT\n"
             "(default: the whole root window)")
      .Value("out", &o.out, "FILE.png", "where the PNG goes (default shot.png)")
      .Value("wait", &o.wait_s, "S", "wait up to S seconds for the window to appear (default 0)")
      .Flag("drawn", &o.drawn, "--title: wait (within --wait) until the window is not all black")
      .Flag("screen", &o.screen, "--title: save the whole screen once the window is there")
      .Flag("list", &o.list, "list the top-level windows and exit");
  if (std::optional<int> exit = cl.ParseOrExit(argc, argv, nullptr)) return *exit;
  if (!(o.wait_s >= 0 && o.wait_s <= 3600))
    return cl.UsageError(InvalidArgument("--wait: must be in [0, 3600] s"));
  if (o.out.empty()) return cl.UsageError(InvalidArgument("--out: must not be empty"));
  return Run(o);
}
