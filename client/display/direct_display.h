// Direct-to-display mode: a whole display driven through VK_KHR_display,
// with no window system in between -- the way HMD compositors drive their
// panels -- for a projector that should show nothing but cvbar's frames.
//
// The display is found on the renderer's physical device (by a substring
// of its name, or the first one), shown in its mode of the placement's size
// (or its preferred, else first, mode) on the first plane that can show it.
// A display that a running X server or another DRM master owns must be
// taken from it first:
//   DirectAcquire::kXlib  VK_EXT_acquire_xlib_display: from the X server on
//                         $DISPLAY (the desktop keeps running; the output
//                         leaves it);
//   DirectAcquire::kDrm   VK_EXT_acquire_drm_display: from a DRM node or
//                         lease fd (a compositor's lease, /dev/dri/cardN);
//   DirectAcquire::kNone  a display nobody holds (a console with no X).
//
// Drivers without display support (Mesa lavapipe: no display at all) give
// one line naming VK_KHR_display and the device, at CreateSurface.
#pragma once

#include <memory>
#include <string>

#include "client/display/display_window.h"
#include "server/base/status.h"

namespace cvbar {

enum class DirectAcquire { kNone, kXlib, kDrm };
// "none", "xlib", "drm"; kInvalidArgument "'x' is not none|xlib|drm".
Result<DirectAcquire> ParseDirectAcquire(const std::string& text);

struct DirectDisplayOptions {
  DirectAcquire acquire = DirectAcquire::kNone;
  std::string drm_device = "/dev/dri/card0";  // kDrm: the node (or a lease fd's /proc path)
};

// Nothing is opened until CreateSurface (the display belongs to a device).
// placement.screen: a substring of the display's name ("" = the first);
// width/height: the mode to pick (0: the preferred one).
Result<std::unique_ptr<DisplayWindow>> OpenDirectDisplay(const WindowPlacement& placement,
                                                         const DirectDisplayOptions& options);

// One VK_KHR_display display of a device, for --list-displays.
struct DirectDisplayInfo {
  std::string name;
  int width = 0, height = 0;  // physical resolution, px
  double refresh_hz = 0;      // of its first mode
};
// The displays `physical` drives (possibly none: lavapipe). The instance
// must have VK_KHR_display enabled.
Result<std::vector<DirectDisplayInfo>> ListDirectDisplays(VkPhysicalDevice physical);

}  // namespace cvbar
