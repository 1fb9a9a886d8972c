// X11 windows for the display sink: one borderless xcb window per output,
// at a position and size in the X screen or covering a named RandR output
// (a projector's connector, "HDMI-1"), and the X screens' outputs for
// cvbar-render --list-displays.
//
// The window is an ordinary top-level window (no override-redirect, so a
// window manager still stacks and closes it) asking for no decorations
// (_MOTIF_WM_HINTS), for its exact position and size (WM_NORMAL_HINTS), and
// with a named output for fullscreen (_NET_WM_STATE_FULLSCREEN). It speaks
// WM_DELETE_WINDOW: the window manager's close button, or a client sending
// that message, ends the run cleanly (Poll().close_requested), as does the
// window being destroyed. It selects the Present extension's CompleteNotify
// events on itself, so every present Mesa's X11 WSI makes of it is reported
// with the X server's time (ust, CLOCK_MONOTONIC on Linux) and frame counter:
// TakePresentCompletions(), the frame loop's present time where the driver
// has no VK_KHR_present_wait.
//
//   WindowPlacement p{.screen = "", .x = 0, .y = 0, .width = 1024, .height = 768};
//   Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(p);  // $DISPLAY
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "client/display/display_window.h"
#include "server/base/status.h"

namespace cvbar {

// Opens $DISPLAY (or `display_name` when not empty) and maps the window;
// waits (at most 2 s) until the X server has mapped it. kUnavailable "cannot
// open X display ':0' ..." without a server, kNotFound naming the output and
// listing the connected ones for an unknown placement.screen,
// kInvalidArgument for a bad placement.
Result<std::unique_ptr<DisplayWindow>> OpenX11Window(const WindowPlacement& placement,
                                                     const std::string& display_name = "");

// One RandR output of an X screen.
struct X11Output {
  std::string name;                         // "HDMI-1"; Xvfb: "screen"
  bool connected = false;                   // a display is plugged in
  bool active = false;                      // it has a CRTC (shows part of the screen)
  int x = 0, y = 0, width = 0, height = 0;  // the CRTC's rectangle, px
  double refresh_hz = 0;                    // of the CRTC's mode, 0 when unknown
};
// The outputs of the X display's first screen. kUnavailable without a server;
// an empty list when the server has no RandR.
Result<std::vector<X11Output>> ListX11Outputs(const std::string& display_name = "");

}  // namespace cvbar
