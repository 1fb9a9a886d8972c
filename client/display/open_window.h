// OpenDisplayWindow: the window (or display) of one output for a backend --
// the one entry the display sink uses, so it needs no backend's header.
//
//   Result<std::unique_ptr<DisplayWindow>> w = OpenDisplayWindow(DisplayBackend::kX11, p);
#pragma once

#include <memory>

#include "client/display/direct_display.h"
#include "client/display/display_window.h"
#include "server/base/status.h"

namespace cvbar {

// X11: $DISPLAY; Wayland: $WAYLAND_DISPLAY; direct: `direct` says how the
// display is taken (direct_display.h).
Result<std::unique_ptr<DisplayWindow>> OpenDisplayWindow(DisplayBackend backend,
                                                         const WindowPlacement& placement,
                                                         const DirectDisplayOptions& direct = {});

}  // namespace cvbar
