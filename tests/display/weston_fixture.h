// A real Wayland compositor for the display tests: weston 10 (Debian 12,
// installed by scripts/setup) on its headless backend, one output named
// "headless", in a fresh XDG_RUNTIME_DIR (mode 0700), with WAYLAND_DISPLAY
// pointing at it while the object lives.
//
// A weston.ini of its own turns desktop-shell's fade animations off. The
// pixman renderer makes the headless output really composite, and
// --debug exposes weston_screenshooter, so `weston-screenshooter` can save
// what the output shows (Screenshot()). A missing weston is a failure, not a
// skip: ok() is false and error() says so.
//
//   Weston weston({.width = 640, .height = 480});
//   ASSERT_TRUE(weston.ok()) << weston.error();
//   OpenWaylandWindow(placement);  // talks to this weston
#pragma once

#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include "tests/integration/process_util.h"
#include "tests/scoped_env.h"
#include "tests/temp_dir.h"

namespace cvbar::testing_util {

struct WestonOptions {
  int width = 640, height = 480;
  std::string shell = "desktop-shell.so";  // kiosk-shell.so: every toplevel fullscreen
};

class Weston {
 public:
  static constexpr const char* kBinary = "/usr/bin/weston";
  static constexpr const char* kSocket = "cvbar-weston";

  explicit Weston(const WestonOptions& options = {})
      : runtime_env_("XDG_RUNTIME_DIR", runtime_.path()),
        display_env_("WAYLAND_DISPLAY", std::string(kSocket)),
        x_env_("DISPLAY", std::nullopt) {
    if (access(kBinary, X_OK) != 0) {
      error_ = std::string(kBinary) + " is missing: apt-get install weston (scripts/setup does)";
      return;
    }
    chmod(runtime_.path().c_str(), 0700);
    // No fades: desktop-shell fades the screen in from black at start-up
    // and windows in as they map, so an early screenshot shows dimmed colours.
    std::ofstream(runtime_.File("weston.ini"))
        << "[shell]\nstartup-animation=none\nanimation=none\nclose-animation=none\n"
           "focus-animation=none\n";
    weston_ = std::make_unique<Child>(
        std::vector<std::string>{
            kBinary, "--backend=headless-backend.so", std::string("--socket=") + kSocket,
            "--width=" + std::to_string(options.width),
            "--height=" + std::to_string(options.height), "--use-pixman",
            "--shell=" + options.shell, "--config=" + runtime_.File("weston.ini"), "--idle-time=0",
            "--debug"},
        log_path());
    // The socket appears once weston listens; clients queue until it runs.
    for (int i = 0; i < 200 && !std::filesystem::exists(runtime_.File(kSocket)); ++i) {
      if (!weston_->running()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    if (!std::filesystem::exists(runtime_.File(kSocket)))
      error_ = "weston did not start; its log:\n" + log();
  }

  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  const std::string& runtime_dir() const { return runtime_.path(); }
  std::string log_path() const { return runtime_.File("weston.log"); }
  std::string log() const {
    std::ifstream in(log_path());
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  // SIGKILL: the compositor goes away as in a crash.
  void Kill() {
    if (weston_) weston_->Kill();
  }

  // Runs weston-screenshooter and returns the PNG it wrote, or "" (see
  // `out` for why).
  std::string Screenshot(std::string* out) const {
    const std::string dir = runtime_.File("shots");
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
    std::filesystem::create_directories(dir);
    CommandResult r = RunCommand("cd '" + dir + "' && timeout 10 weston-screenshooter");
    *out = r.out;
    for (const auto& entry : std::filesystem::directory_iterator(dir))
      if (entry.path().extension() == ".png") return entry.path().string();
    return "";
  }

 private:
  TempDir runtime_;
  ScopedEnv runtime_env_, display_env_, x_env_;
  std::unique_ptr<Child> weston_;  // stopped (SIGTERM) before the folder goes
  std::string error_;
};

}  // namespace cvbar::testing_util
