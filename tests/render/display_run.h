// Runs of the cvbar-render binary for the display sink tests: the scene
// every run renders (the 16^3 cube of test_canvas.h from a fixed head), a
// run to its end with stdout and stderr apart, and DisplayRun, a run that
// presents under Xvfb until the test closes its window.
//
//   DisplayRun run(xvfb.display(), Scene(dir) + " --sink display --frames 100000", dir);
//   Result<std::vector<X11TopWindow>> w = run.Windows(2);
//   Result<cv::Mat> shot = run.Shot((*w)[0]);
//   EXPECT_EQ(run.Close((*w)[0]), 0);
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <opencv2/core.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/display/x11_capture.h"
#include "tests/integration/process_util.h"
#include "tests/render/test_canvas.h"
#include "tests/temp_dir.h"

namespace cvbar::testing_util {

inline std::string Render() { return BinDir() + "/cvbar-render"; }

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The scene of every run: the 16^3 cube (test_canvas.h) seen from a fixed
// head, small frames.
inline std::string Scene(const TempDir& dir, int width = 160, int height = 120) {
  return "--head 0,0,0.6 --volume " + WriteTestVolume(dir.path()) +
         " --raw-dims 16,16,16 --raw-spacing-mm 8,8,8 --width " + std::to_string(width) +
         " --height " + std::to_string(height);
}

struct Ran {
  int rc = -1;
  std::string out, err;  // stdout; stderr without the info log (CVBAR_LOG=warn)
};
// Runs cvbar-render to its end (arguments without spaces in them); `env`:
// env(1) options before it ("-u CVBAR_VK_VALIDATION").
inline Ran RunRender(const std::string& args, const TempDir& dir, const std::string& env = "") {
  const std::string err = dir.File("stderr.txt");
  testing_util::CommandResult r = testing_util::RunCommand(
      "{ env " + env + " CVBAR_LOG=warn " + Render() + " " + args + " 2>" + err + "; }");
  return {r.exit_code, r.out, ReadText(err)};
}

// A cvbar-render that presents for as long as the test needs: its windows,
// each one's picture once it is on screen, and its end by a closed window.
class DisplayRun {
 public:
  DisplayRun(const std::string& display, const std::string& args, const TempDir& dir)
      : display_(display), log_(dir.File("render.log")) {
    std::vector<std::string> argv = {Render()};
    std::istringstream in(args);
    for (std::string a; in >> a;) argv.push_back(a);
    child_ = std::make_unique<Child>(argv, log_);
  }
  std::string log() const { return ReadText(log_); }
  Child& child() { return *child_; }

  // The mapped windows "cvbar-render output 0".."n-1" (at most 60 s; the run
  // loads the volume and builds its pipelines first).
  Result<std::vector<X11TopWindow>> Windows(int n) {
    std::vector<X11TopWindow> windows;
    for (int tries = 0; tries < 1200; ++tries) {
      if (!child_->running())
        return Internal("cvbar-render exited (" + std::to_string(child_->exit_code()) +
                        ") before its windows; its log:\n" + log());
      windows.clear();
      for (int i = 0; i < n; ++i) {
        Result<X11TopWindow> w =
            testing_util::FindX11Window(display_, "cvbar-render output " + std::to_string(i));
        if (w.ok()) windows.push_back(*w);
      }
      if (int(windows.size()) == n) return windows;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return Status(StatusCode::kDeadlineExceeded,
                  "no " + std::to_string(n) + " cvbar-render windows in 60 s; log:\n" + log());
  }

  // The window's picture once frames are on it: not all black, and the
  // same in two captures in a row (a fixed head renders the same frame).
  Result<cv::Mat> Shot(const X11TopWindow& w) {
    cv::Mat last;
    for (int tries = 0; tries < 600; ++tries) {
      CVBAR_ASSIGN_OR_RETURN(cv::Mat bgr, testing_util::CaptureX11Window(display_, w.id));
      const bool drawn = cv::countNonZero(bgr.reshape(1)) > 0;
      if (drawn && !last.empty() && cv::norm(bgr, last, cv::NORM_INF) == 0) return bgr;
      if (drawn) last = bgr;
      if (!child_->running()) return Internal("cvbar-render exited; its log:\n" + log());
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return Status(StatusCode::kDeadlineExceeded,
                  "window '" + w.title + "' never showed a steady frame");
  }

  // Sends the window manager's close to `w` and waits (at most 30 s) for
  // the exit; the exit code, -1 when it did not end.
  int Close(const X11TopWindow& w) {
    EXPECT_TRUE(testing_util::SendX11DeleteWindow(display_, w.id).ok());
    return child_->WaitExit(30) ? child_->exit_code() : -1;
  }

 private:
  std::string display_, log_;
  std::unique_ptr<Child> child_;  // SIGTERM at the end, if still running
};

// The integer right after the first `prefix` in `text` that one follows;
// -1 when none does.
inline int IntAfter(const std::string& text, const std::string& prefix) {
  for (size_t at = text.find(prefix); at != std::string::npos; at = text.find(prefix, at + 1)) {
    const char* from = text.c_str() + at + prefix.size();
    char* end = nullptr;
    const long v = std::strtol(from, &end, 10);
    if (end != from) return int(v);
  }
  return -1;
}

}  // namespace cvbar::testing_util
