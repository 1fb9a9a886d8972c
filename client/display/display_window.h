// DisplayWindow: a place on a real display that a Vulkan swapchain presents
// to -- an X11 window (x11_window.h), a Wayland toplevel (wayland_window.h)
// or a whole display driven without a window system (direct_display.h).
//
// A window is made before the Vulkan instance exists (it needs none); the
// swapchain (swapchain.h) asks it for a VkSurfaceKHR on the renderer's
// instance, and the frame loop polls it once per frame for the window
// system's events (close, resize, loss), so a closed window ends the run and
// a resized one gets a new swapchain instead of a hang.
//
//   Result<std::unique_ptr<DisplayWindow>> w = OpenX11Window(placement);
//   VkSurfaceKHR surface;  // destroyed by the caller, before the window
//   CVBAR_RETURN_IF_ERROR((*w)->CreateSurface(instance, &surface));
//   WindowEvents e = (*w)->Poll();
//   if (e.close_requested) ...;
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

// Which window system a display output uses.
enum class DisplayBackend {
  kX11,      // xcb window ($DISPLAY)
  kWayland,  // xdg toplevel ($WAYLAND_DISPLAY)
  kDirect,   // VK_KHR_display: a whole display, no window system
};
// "x11", "wayland", "direct".
const char* DisplayBackendName(DisplayBackend backend);
// Parses the names above, and "auto": Wayland when $WAYLAND_DISPLAY is set and
// $DISPLAY is not, else X11. kInvalidArgument "'x' is not auto|x11|wayland|direct".
Result<DisplayBackend> ParseDisplayBackend(const std::string& text);

// Where one output goes.
struct WindowPlacement {
  // A screen by name (an X RandR output such as "HDMI-1", a Wayland output,
  // a VK_KHR_display display): the window covers it, borderless. Empty: the
  // position and size below.
  std::string screen;
  int x = 0, y = 0;           // top-left in the logical screen, px (X11; Wayland places itself)
  int width = 0, height = 0;  // px, >= 1
  std::string title = "cvbar-render";
  // Sizes in [1, 16384], coordinates in [-65536, 65536].
  Status Check() const;
};

// What happened to a window since the last Poll().
struct WindowEvents {
  bool close_requested = false;  // the window manager's close, or the window went away
  bool resized = false;          // width/height changed: the swapchain is recreated
  bool lost = false;             // the window system connection failed (X server gone)
  std::string why;               // one line when lost or closed by force
};

// A window system's report of when a present reached the screen.
struct PresentCompletion {
  uint64_t serial = 0;       // the n-th completed present on this window, from 1
  int64_t monotonic_ns = 0;  // CLOCK_MONOTONIC time the image was shown
  uint64_t msc = 0;          // the display's frame counter (vblanks) then
  bool skipped = false;      // replaced before it was shown (MAILBOX/IMMEDIATE)
};

class DisplayWindow {
 public:
  virtual ~DisplayWindow() = default;
  virtual DisplayBackend backend() const = 0;
  // Where the window is (after a fullscreen placement: the screen's rectangle).
  virtual const WindowPlacement& placement() const = 0;
  // Instance extensions CreateSurface needs (VK_KHR_surface and the
  // platform's).
  virtual std::vector<const char*> InstanceExtensions() const = 0;
  // A surface on `instance` for `physical` (direct mode picks the display on
  // it). kUnavailable with one line naming what is missing.
  virtual Status CreateSurface(VkInstance instance, VkPhysicalDevice physical,
                               VkSurfaceKHR* surface) = 0;
  // The window system's events since the last call; never blocks.
  virtual WindowEvents Poll() = 0;
  // Present completions the window system reported since the last call, in
  // order (X11's Present extension; empty where the window system gives none).
  virtual std::vector<PresentCompletion> TakePresentCompletions() { return {}; }
  // The display's refresh period in ns when the window system knows it
  // (RandR mode of the screen the window is on), else 0.
  virtual int64_t refresh_period_ns() const { return 0; }
};

}  // namespace cvbar
