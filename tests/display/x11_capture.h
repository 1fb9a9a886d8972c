// What an X server shows, read back for the display tests and for
// cvbar-x11-shot: the top-level windows (title, position, size, mapped) and
// the pixels of a window or of the root window, through xcb_get_image.
//
// On Xvfb (no compositor) a window's pixels are what the screen shows in its
// rectangle: Mesa's software X11 WSI (lavapipe) puts each presented image
// into the window with xcb_put_image, so a capture holds the presented bytes.
// The image is ZPixmap of the window's visual (24 or 32 bits per pixel,
// 8-bit channels at the visual's masks), returned as BGR (CV_8UC3, the
// order cv::imwrite expects).
//
// Every call opens its own connection to `display` (":77"; "" = $DISPLAY)
// and closes it, so a test talks to the server beside the code it tests.
//
//   Result<X11TopWindow> w = FindX11Window(":77", "output 0");
//   Result<cv::Mat> bgr = CaptureX11Window(":77", w->id);
//   SendX11DeleteWindow(":77", w->id);  // as a window manager's close button
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar::testing_util {

struct X11TopWindow {
  uint32_t id = 0;
  std::string title;  // _NET_WM_NAME, else WM_NAME; "" when it has none
  int x = 0, y = 0;   // top-left in the root window, px
  int width = 0, height = 0;
  bool mapped = false;  // viewable (map state IsViewable)
};

// The root window's children, bottom to top. kUnavailable without a server
// ("cannot open X display ':77'").
Result<std::vector<X11TopWindow>> ListX11Windows(const std::string& display);
// The first mapped top-level window whose title contains `title_part`.
// kNotFound listing the mapped windows' titles.
Result<X11TopWindow> FindX11Window(const std::string& display, const std::string& title_part);
// The pixels of window `id` (0: the root window, the whole screen) as BGR.
// kNotFound for a window that is gone or not viewable, kUnimplemented for a
// pixel format other than 24/32 bpp with 8-bit channels.
Result<cv::Mat> CaptureX11Window(const std::string& display, uint32_t id);
// Sends window `id` the WM_PROTOCOLS / WM_DELETE_WINDOW client message a
// window manager sends when the user closes it.
Status SendX11DeleteWindow(const std::string& display, uint32_t id);
// Destroys window `id` from this (another) client, as xkill does.
Status DestroyX11Window(const std::string& display, uint32_t id);

}  // namespace cvbar::testing_util
