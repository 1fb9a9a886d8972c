// A real X server for the display tests: Xvfb (package xvfb, installed by
// scripts/setup) on a free display number, one screen of width x height x 24
// with RandR's single output "screen", a black root window (-br, so a
// screenshot shows only the windows), no TCP, and no reset when the last
// client disconnects (a server that resets refuses connections meanwhile, so
// a test's next connection would fail at random). While the object lives,
// DISPLAY names it and WAYLAND_DISPLAY is unset (so `--display auto` is X11);
// the destructor stops Xvfb (and removes the socket and lock file a killed
// one leaves). A missing Xvfb is a failure, not a skip: ok()
// is false and error() says so.
//
// The display number is tried from a random base upwards, skipping numbers
// whose lock file or socket exists; the server is up once its socket
// /tmp/.X11-unix/XN exists and an xcb_connect succeeds (at most 10 s).
//
//   Xvfb x({.width = 640, .height = 480});
//   ASSERT_TRUE(x.ok()) << x.error();
//   OpenX11Window(placement);  // on x.display()
#pragma once

#include <unistd.h>
#include <xcb/xcb.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>

#include "tests/integration/process_util.h"
#include "tests/scoped_env.h"
#include "tests/temp_dir.h"

namespace cvbar::testing_util {

struct XvfbOptions {
  int width = 640, height = 480;
};

class Xvfb {
 public:
  static constexpr const char* kBinary = "/usr/bin/Xvfb";

  explicit Xvfb(const XvfbOptions& options = {}) : wayland_env_("WAYLAND_DISPLAY", std::nullopt) {
    if (access(kBinary, X_OK) != 0) {
      error_ = std::string(kBinary) + " is missing: apt-get install xvfb (scripts/setup does)";
      return;
    }
    std::random_device seed;
    const int base = 200 + int(seed() % 20000);
    for (int n = base; n < base + 8 && display_.empty(); ++n) {
      if (std::filesystem::exists(Lock(n)) || std::filesystem::exists(Socket(n))) continue;
      Start(n, options);
    }
    if (display_.empty()) {
      error_ = "Xvfb did not start on any of :" + std::to_string(base) +
               "..:" + std::to_string(base + 7) + "; its last log:\n" + log();
      return;
    }
    display_env_.emplace("DISPLAY", display_);
  }

  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  const std::string& display() const { return display_; }  // ":N"
  std::string log() const {
    std::ifstream in(dir_.File("xvfb.log"));
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  ~Xvfb() {
    if (xvfb_) xvfb_->Stop();
    RemoveLeftovers();
  }
  Xvfb(const Xvfb&) = delete;
  Xvfb& operator=(const Xvfb&) = delete;
  // SIGKILL: the server goes away as in a crash (its socket and lock file,
  // which a crash leaves, are removed).
  void Kill() {
    if (xvfb_) xvfb_->Kill();
    RemoveLeftovers();
  }

 private:
  static std::string Socket(int n) { return "/tmp/.X11-unix/X" + std::to_string(n); }
  static std::string Lock(int n) { return "/tmp/.X" + std::to_string(n) + "-lock"; }

  // After the server is gone: what a killed one leaves behind. Once only,
  // as the number is free for another server afterwards.
  void RemoveLeftovers() {
    if (display_.empty() || cleaned_) return;
    cleaned_ = true;
    const int n = std::stoi(display_.substr(1));
    std::error_code ec;
    std::filesystem::remove(Socket(n), ec);
    std::filesystem::remove(Lock(n), ec);
  }

  void Start(int n, const XvfbOptions& options) {
    const std::string name = ":" + std::to_string(n);
    xvfb_ =
        std::make_unique<Child>(std::vector<std::string>{kBinary, name, "-screen", "0",
                                                         std::to_string(options.width) + "x" +
                                                             std::to_string(options.height) + "x24",
                                                         "-nolisten", "tcp", "-noreset", "-br"},
                                dir_.File("xvfb.log"));
    for (int i = 0; i < 400 && xvfb_->running(); ++i) {
      if (std::filesystem::exists(Socket(n))) {
        xcb_connection_t* c = xcb_connect(name.c_str(), nullptr);
        const bool up = xcb_connection_has_error(c) == 0;
        xcb_disconnect(c);
        if (up) {
          display_ = name;
          return;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    xvfb_.reset();  // another server took the number, or it never came up
  }

  TempDir dir_;
  ScopedEnv wayland_env_;
  std::optional<ScopedEnv> display_env_;
  std::unique_ptr<Child> xvfb_;  // stopped (SIGTERM) before the folder goes
  std::string display_;
  std::string error_;
  bool cleaned_ = false;
};

}  // namespace cvbar::testing_util
