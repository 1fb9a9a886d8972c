// The Wayland window (client/display/wayland_window.h) against a real
// compositor, weston's headless backend (weston_fixture.h): the error
// without a compositor, the output listing, a window's first configure and
// size, fullscreen on a named output, Poll() that never blocks, a
// compositor that never answers, and one that dies under an open window.
#include "client/display/wayland_window.h"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>

#include "tests/display/weston_fixture.h"

namespace cvbar {
namespace {

using testing_util::ScopedEnv;
using testing_util::TempDir;
using testing_util::Weston;
using testing_util::WestonOptions;

WindowPlacement Windowed(int width, int height) {
  WindowPlacement p;
  p.width = width;
  p.height = height;
  p.title = "cvbar wayland test";
  return p;
}

WindowPlacement OnScreen(const std::string& screen) {
  WindowPlacement p;
  p.screen = screen;
  return p;
}

TEST(WaylandWindow, WithoutACompositorTheErrorIsOneLineNamingTheSocket) {
  TempDir empty;
  ScopedEnv runtime("XDG_RUNTIME_DIR", empty.path());
  ScopedEnv display("WAYLAND_DISPLAY", std::string("cvbar-nobody"));
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kUnavailable);
  const std::string& m = w.status().message();
  EXPECT_NE(m.find("WAYLAND_DISPLAY=cvbar-nobody"), std::string::npos) << m;
  EXPECT_NE(m.find(empty.File("cvbar-nobody")), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;

  Result<std::vector<WaylandOutput>> outputs = ListWaylandOutputs();
  ASSERT_FALSE(outputs.ok());
  EXPECT_EQ(outputs.status().message(), m);
}

TEST(WaylandWindow, WithoutARuntimeDirTheErrorSaysSo) {
  ScopedEnv runtime("XDG_RUNTIME_DIR", std::nullopt);
  ScopedEnv display("WAYLAND_DISPLAY", std::nullopt);
  Result<std::vector<WaylandOutput>> outputs = ListWaylandOutputs();
  ASSERT_FALSE(outputs.ok());
  EXPECT_NE(outputs.status().message().find("WAYLAND_DISPLAY unset, so wayland-0"),
            std::string::npos)
      << outputs.status().message();
  EXPECT_NE(outputs.status().message().find("XDG_RUNTIME_DIR, which is unset"), std::string::npos)
      << outputs.status().message();
}

TEST(WaylandWindow, ACompositorThatNeverAnswersTimesOut) {
  // A socket that listens but is never served: connect() succeeds, the
  // registry roundtrip gets no answer.
  TempDir dir;
  ScopedEnv runtime("XDG_RUNTIME_DIR", dir.path());
  ScopedEnv display("WAYLAND_DISPLAY", std::string("cvbar-mute"));
  const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", dir.File("cvbar-mute").c_str());
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(listen(fd, 4), 0);
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  close(fd);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(w.status().message(), "Wayland registry: no answer from the compositor in 2000 ms");
}

TEST(WaylandWindow, ListsTheHeadlessOutput) {
  Weston weston({.width = 640, .height = 480});
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::vector<WaylandOutput>> outputs = ListWaylandOutputs();
  ASSERT_TRUE(outputs.ok()) << outputs.status().ToString();
  ASSERT_EQ(outputs->size(), 1u);
  const WaylandOutput& o = (*outputs)[0];
  // weston 10 offers wl_output 3: the name comes from xdg-output.
  EXPECT_EQ(o.name, "headless");
  EXPECT_FALSE(o.description.empty());
  EXPECT_EQ(o.width, 640);
  EXPECT_EQ(o.height, 480);
  EXPECT_EQ(o.x, 0);
  EXPECT_EQ(o.y, 0);
  EXPECT_EQ(o.refresh_mhz, 60000);
  const std::string text = FormatWaylandOutputs(*outputs);
  EXPECT_EQ(text.rfind("headless: ", 0), 0u) << text;
  EXPECT_NE(text.find("640x480+0+0 @ 60.000 Hz"), std::string::npos) << text;
}

TEST(WaylandWindow, AWindowIsConfiguredAtTheSizeItAsked) {
  Weston weston;
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_EQ((*w)->backend(), DisplayBackend::kWayland);
  EXPECT_EQ((*w)->placement().width, 320);
  EXPECT_EQ((*w)->placement().height, 200);
  EXPECT_EQ((*w)->placement().title, "cvbar wayland test");
  const std::vector<const char*> ext = (*w)->InstanceExtensions();
  auto has = [&ext](const char* name) {
    return std::any_of(ext.begin(), ext.end(),
                       [name](const char* e) { return std::strcmp(e, name) == 0; });
  };
  EXPECT_TRUE(has("VK_KHR_surface"));
  EXPECT_TRUE(has("VK_KHR_wayland_surface"));
  WindowEvents e = (*w)->Poll();
  EXPECT_FALSE(e.resized || e.close_requested || e.lost) << e.why;
}

TEST(WaylandWindow, TheCompositorsSizeWinsOverTheRequest) {
  // kiosk-shell makes every toplevel fullscreen: the configure says 800x600.
  Weston weston({.width = 800, .height = 600, .shell = "kiosk-shell.so"});
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_EQ((*w)->placement().width, 800);
  EXPECT_EQ((*w)->placement().height, 600);
  // The first configure is before any swapchain: no resize to report.
  EXPECT_FALSE((*w)->Poll().resized);
}

TEST(WaylandWindow, FullscreenOnANamedOutputTakesItsRectangleAndRefresh) {
  Weston weston({.width = 640, .height = 360});
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(OnScreen("headless"));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_EQ((*w)->placement().screen, "headless");
  EXPECT_EQ((*w)->placement().x, 0);
  EXPECT_EQ((*w)->placement().y, 0);
  EXPECT_EQ((*w)->placement().width, 640);
  EXPECT_EQ((*w)->placement().height, 360);
  EXPECT_EQ((*w)->refresh_period_ns(), 16666666);  // 60 Hz
}

TEST(WaylandWindow, AnUnknownOutputIsNotFoundAndTheOutputsAreListed) {
  Weston weston;
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(OnScreen("HDMI-9"));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(w.status().message(), "no Wayland output 'HDMI-9' (outputs: headless)");
}

TEST(WaylandWindow, ABadWindowSizeIsRefusedBeforeConnecting) {
  // No weston: the placement check comes first.
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(0, 200));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kInvalidArgument);
}

TEST(WaylandWindow, PollNeverBlocks) {
  Weston weston;
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  // Nothing is coming: a Poll that waited for events would hang here
  // (and time out under ctest) instead of returning 1000 empty reports.
  int empty = 0;
  for (int i = 0; i < 1000; ++i) {
    WindowEvents e = (*w)->Poll();
    empty += !(e.resized || e.close_requested || e.lost);
  }
  EXPECT_EQ(empty, 1000);
}

TEST(WaylandWindow, AKilledCompositorIsReportedLost) {
  Weston weston;
  ASSERT_TRUE(weston.ok()) << weston.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(Windowed(320, 200));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  weston.Kill();
  // The kernel closes the socket when weston dies; the next Poll reads EOF.
  WindowEvents e;
  for (int i = 0; i < 500 && !e.lost; ++i) {
    e = (*w)->Poll();
    if (!e.lost) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(e.lost);
  EXPECT_TRUE(e.close_requested);
  EXPECT_NE(e.why.find("Wayland connection (WAYLAND_DISPLAY=cvbar-weston"), std::string::npos)
      << e.why;
  EXPECT_NE(e.why.find("lost: "), std::string::npos) << e.why;
  EXPECT_EQ(e.why.find('\n'), std::string::npos) << e.why;
  // It stays lost, and polling a dead connection still returns at once.
  EXPECT_TRUE((*w)->Poll().lost);
}

}  // namespace
}  // namespace cvbar
