// The backend switch of the display sink (open_window.h).
#include "client/display/open_window.h"

#include "client/display/wayland_window.h"
#include "client/display/x11_window.h"

namespace cvbar {

Result<std::unique_ptr<DisplayWindow>> OpenDisplayWindow(DisplayBackend backend,
                                                         const WindowPlacement& placement,
                                                         const DirectDisplayOptions& direct) {
  switch (backend) {
    case DisplayBackend::kX11:
      return OpenX11Window(placement);
    case DisplayBackend::kWayland:
      return OpenWaylandWindow(placement);
    case DisplayBackend::kDirect:
      return OpenDirectDisplay(placement, direct);
  }
  return InvalidArgument("unknown display backend");
}

}  // namespace cvbar
