// The X11 window (client/display/x11_window.h) against a real X server,
// Xvfb (xvfb_fixture.h): a window mapped exactly at its placement, the
// RandR output listing, an unknown output, the window manager's close
// (WM_DELETE_WINDOW) and a window destroyed by another client, the error
// without a server, and Poll(), which never blocks, even once the server is
// gone.
#include "client/display/x11_window.h"

#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <thread>

#include "tests/display/x11_capture.h"
#include "tests/display/xvfb_fixture.h"

namespace cvbar {
namespace {

using testing_util::FindX11Window;
using testing_util::ScopedEnv;
using testing_util::X11TopWindow;
using testing_util::Xvfb;

WindowPlacement At(int x, int y, int width, int height, const std::string& title) {
  WindowPlacement p;
  p.x = x;
  p.y = y;
  p.width = width;
  p.height = height;
  p.title = title;
  return p;
}

// Polls (at most ~5 s, each Poll() itself never waits) until `done` holds
// for the merged events; returns them.
template <typename Done>
WindowEvents PollUntil(DisplayWindow& w, Done done) {
  WindowEvents all;
  for (int i = 0; i < 500 && !done(all); ++i) {
    const WindowEvents e = w.Poll();
    all.close_requested |= e.close_requested;
    all.resized |= e.resized;
    all.lost |= e.lost;
    if (!e.why.empty()) all.why = e.why;
    if (!done(all)) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return all;
}

// Poll() on another thread returns within a generous bound (a hang fails
// the test instead of the whole run).
WindowEvents PollReturns(DisplayWindow& w) {
  std::future<WindowEvents> f = std::async(std::launch::async, [&w] { return w.Poll(); });
  EXPECT_EQ(f.wait_for(std::chrono::seconds(20)), std::future_status::ready) << "Poll() blocked";
  return f.get();
}

TEST(X11Window, IsMappedExactlyAtItsPlacement) {
  Xvfb x({.width = 800, .height = 600});
  ASSERT_TRUE(x.ok()) << x.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(123, 45, 321, 234, "cvbar at test"));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_EQ((*w)->backend(), DisplayBackend::kX11);
  EXPECT_EQ((*w)->placement().x, 123);
  EXPECT_EQ((*w)->placement().width, 321);
  // OpenX11Window returns once the server mapped it: no waiting here.
  Result<X11TopWindow> seen = FindX11Window(x.display(), "cvbar at test");
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  EXPECT_TRUE(seen->mapped);
  EXPECT_EQ(seen->title, "cvbar at test");
  EXPECT_EQ(seen->x, 123);
  EXPECT_EQ(seen->y, 45);
  EXPECT_EQ(seen->width, 321);
  EXPECT_EQ(seen->height, 234);
  // A second window elsewhere, on the display named explicitly.
  {
    ScopedEnv no_display("DISPLAY", std::nullopt);
    Result<std::unique_ptr<DisplayWindow>> w2 =
        OpenX11Window(At(0, 300, 64, 48, "cvbar second"), x.display());
    ASSERT_TRUE(w2.ok()) << w2.status().ToString();
    Result<X11TopWindow> s2 = FindX11Window(x.display(), "cvbar second");
    ASSERT_TRUE(s2.ok()) << s2.status().ToString();
    EXPECT_EQ(s2->x, 0);
    EXPECT_EQ(s2->y, 300);
    EXPECT_EQ(s2->width, 64);
    EXPECT_EQ(s2->height, 48);
  }
  // Closed with the object: the window is gone from the server.
  w->reset();
  Result<X11TopWindow> gone = FindX11Window(x.display(), "cvbar at test");
  EXPECT_EQ(gone.status().code(), StatusCode::kNotFound) << gone.status().ToString();
}

TEST(X11Window, ListsXvfbsOutputAndCoversIt) {
  Xvfb x({.width = 640, .height = 360});
  ASSERT_TRUE(x.ok()) << x.error();
  Result<std::vector<X11Output>> outputs = ListX11Outputs();
  ASSERT_TRUE(outputs.ok()) << outputs.status().ToString();
  ASSERT_EQ(outputs->size(), 1u);
  const X11Output& o = (*outputs)[0];
  EXPECT_EQ(o.name, "screen");
  EXPECT_TRUE(o.connected);
  EXPECT_TRUE(o.active);
  EXPECT_EQ(o.x, 0);
  EXPECT_EQ(o.y, 0);
  EXPECT_EQ(o.width, 640);
  EXPECT_EQ(o.height, 360);

  // A window on the named output takes its rectangle.
  WindowPlacement p;
  p.screen = "screen";
  p.title = "cvbar fullscreen";
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(p);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_EQ((*w)->placement().width, 640);
  EXPECT_EQ((*w)->placement().height, 360);
  Result<X11TopWindow> seen = FindX11Window(x.display(), "cvbar fullscreen");
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  EXPECT_EQ(seen->x, 0);
  EXPECT_EQ(seen->y, 0);
  EXPECT_EQ(seen->width, 640);
  EXPECT_EQ(seen->height, 360);
  // The period follows the output's mode; Xvfb's has no rate (0 Hz): 0.
  EXPECT_NEAR(double((*w)->refresh_period_ns()), o.refresh_hz > 0 ? 1e9 / o.refresh_hz : 0.0, 1.0);
}

TEST(X11Window, AnUnknownOutputIsNotFoundListingTheActiveOnes) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  WindowPlacement p;
  p.screen = "HDMI-9";
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(p);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(w.status().message(),
            "X output 'HDMI-9' is not an active RandR output (active: screen)");
}

TEST(X11Window, TheWindowManagersCloseIsReported) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(10, 10, 100, 80, "cvbar close me"));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  const WindowEvents quiet = PollReturns(**w);
  EXPECT_FALSE(quiet.close_requested || quiet.lost || quiet.resized) << quiet.why;
  Result<X11TopWindow> seen = FindX11Window(x.display(), "cvbar close me");
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  ASSERT_TRUE(testing_util::SendX11DeleteWindow(x.display(), seen->id).ok());
  const WindowEvents e = PollUntil(**w, [](const WindowEvents& e) { return e.close_requested; });
  EXPECT_TRUE(e.close_requested);
  EXPECT_FALSE(e.lost) << e.why;
  // Reported once: the next Poll() is quiet again, the window still there.
  EXPECT_FALSE((*w)->Poll().close_requested);
  EXPECT_TRUE(FindX11Window(x.display(), "cvbar close me").ok());
}

TEST(X11Window, AWindowDestroyedByAnotherClientIsAClose) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(0, 0, 50, 40, "cvbar xkill"));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  Result<X11TopWindow> seen = FindX11Window(x.display(), "cvbar xkill");
  ASSERT_TRUE(seen.ok()) << seen.status().ToString();
  ASSERT_TRUE(testing_util::DestroyX11Window(x.display(), seen->id).ok());
  const WindowEvents e = PollUntil(**w, [](const WindowEvents& e) { return e.close_requested; });
  EXPECT_TRUE(e.close_requested);
  EXPECT_EQ(e.why, "the window was destroyed");
  EXPECT_FALSE(e.lost);
  // The destructor must not destroy a window that is gone (an X error would
  // not be fatal, but the window id may be reused).
  w->reset();
}

TEST(X11Window, WithoutAServerTheErrorNamesTheDisplay) {
  // A display number nobody serves (the fixture's numbers start at 200).
  ScopedEnv display("DISPLAY", std::string(":7"));
  if (std::filesystem::exists("/tmp/.X11-unix/X7")) GTEST_FAIL() << ":7 is served here";
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(0, 0, 64, 48, "x"));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(w.status().message(),
            "cannot open X display ':7' ($DISPLAY); is an X server (or Xvfb) running?");
  // An explicit name wins over $DISPLAY and is the one named.
  w = OpenX11Window(At(0, 0, 64, 48, "x"), ":8");
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("':8'"), std::string::npos) << w.status().message();
  Result<std::vector<X11Output>> outputs = ListX11Outputs();
  ASSERT_FALSE(outputs.ok());
  EXPECT_EQ(outputs.status().code(), StatusCode::kUnavailable);
  // Unset: said so.
  ScopedEnv unset("DISPLAY", std::nullopt);
  w = OpenX11Window(At(0, 0, 64, 48, "x"));
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("'(unset)'"), std::string::npos) << w.status().message();
}

TEST(X11Window, ABadPlacementIsInvalidBeforeAnyConnection) {
  ScopedEnv display("DISPLAY", std::string(":7"));
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(0, 0, 0, 48, "x"));
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kInvalidArgument) << w.status().ToString();
}

TEST(X11Window, PollNeverBlocksAndReportsALostServer) {
  auto x = std::make_unique<Xvfb>();
  ASSERT_TRUE(x->ok()) << x->error();
  Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(At(0, 0, 64, 48, "cvbar lost"));
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  for (int i = 0; i < 3; ++i) {
    const WindowEvents e = PollReturns(**w);
    EXPECT_FALSE(e.close_requested || e.lost) << e.why;
  }
  EXPECT_TRUE((*w)->TakePresentCompletions().empty());  // nothing presented
  x->Kill();
  const WindowEvents e = PollUntil(**w, [](const WindowEvents& e) { return e.lost; });
  EXPECT_TRUE(e.lost);
  EXPECT_EQ(e.why, "the X server connection was lost");
  PollReturns(**w);  // and still never blocks
}

}  // namespace
}  // namespace cvbar
