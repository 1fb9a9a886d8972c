// The display backend names and the placement check (display_window.h).
#include "client/display/display_window.h"

#include <cstdlib>

namespace cvbar {

const char* DisplayBackendName(DisplayBackend backend) {
  switch (backend) {
    case DisplayBackend::kX11:
      return "x11";
    case DisplayBackend::kWayland:
      return "wayland";
    case DisplayBackend::kDirect:
      return "direct";
  }
  return "?";
}

Result<DisplayBackend> ParseDisplayBackend(const std::string& text) {
  if (text == "x11") return DisplayBackend::kX11;
  if (text == "wayland") return DisplayBackend::kWayland;
  if (text == "direct") return DisplayBackend::kDirect;
  if (text == "auto") {
    const char* wayland = std::getenv("WAYLAND_DISPLAY");
    const char* x = std::getenv("DISPLAY");
    const bool has_wayland = wayland != nullptr && *wayland != '\0';
    const bool has_x = x != nullptr && *x != '\0';
    return has_wayland && !has_x ? DisplayBackend::kWayland : DisplayBackend::kX11;
  }
  return InvalidArgument("'" + text + "' is not auto|x11|wayland|direct");
}

Status WindowPlacement::Check() const {
  if (width < 1 || width > 16384 || height < 1 || height > 16384) {
    return InvalidArgument("window size " + std::to_string(width) + "x" + std::to_string(height) +
                           " is outside 1..16384");
  }
  if (x < -65536 || x > 65536 || y < -65536 || y > 65536) {
    return InvalidArgument("window position " + std::to_string(x) + "," + std::to_string(y) +
                           " is outside -65536..65536");
  }
  return OkStatus();
}

}  // namespace cvbar
