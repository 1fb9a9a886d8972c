// VK_KHR_display surfaces and display acquisition (direct_display.h).
#include "client/display/direct_display.h"

#include <X11/Xlib.h>
#include <X11/extensions/Xrandr.h>
#include <fcntl.h>
#include <unistd.h>
// After Xlib and Xrandr: the platform header needs their types.
#include <vulkan/vulkan_xlib.h>
#include <vulkan/vulkan_xlib_xrandr.h>
// Xlib's macros that collide with cvbar's names.
#undef Status
#undef None

#include <cerrno>
#include <cmath>
#include <cstring>
#include <vector>

#include "client/gpu/vulkan_check.h"

namespace cvbar {
namespace {

std::string DeviceName(VkPhysicalDevice p) {
  VkPhysicalDeviceProperties props;
  vkGetPhysicalDeviceProperties(p, &props);
  return props.deviceName;
}

Result<std::vector<VkDisplayPropertiesKHR>> Displays(VkPhysicalDevice p) {
  uint32_t n = 0;
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceDisplayPropertiesKHR(p, &n, nullptr));
  std::vector<VkDisplayPropertiesKHR> displays(n);
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceDisplayPropertiesKHR(p, &n, displays.data()));
  displays.resize(n);
  return displays;
}

class DirectDisplay final : public DisplayWindow {
 public:
  DirectDisplay(WindowPlacement placement, DirectDisplayOptions options)
      : placement_(std::move(placement)), options_(std::move(options)) {}
  ~DirectDisplay() override {
    if (x_display_ != nullptr) XCloseDisplay(x_display_);
    if (drm_fd_ >= 0) close(drm_fd_);
  }

  DisplayBackend backend() const override { return DisplayBackend::kDirect; }
  const WindowPlacement& placement() const override { return placement_; }
  std::vector<const char*> InstanceExtensions() const override {
    std::vector<const char*> ext = {VK_KHR_SURFACE_EXTENSION_NAME, VK_KHR_DISPLAY_EXTENSION_NAME};
    if (options_.acquire != DirectAcquire::kNone)
      ext.push_back(VK_EXT_DIRECT_MODE_DISPLAY_EXTENSION_NAME);
    if (options_.acquire == DirectAcquire::kXlib)
      ext.push_back(VK_EXT_ACQUIRE_XLIB_DISPLAY_EXTENSION_NAME);
    if (options_.acquire == DirectAcquire::kDrm)
      ext.push_back(VK_EXT_ACQUIRE_DRM_DISPLAY_EXTENSION_NAME);
    return ext;
  }

  Status CreateSurface(VkInstance instance, VkPhysicalDevice physical,
                       VkSurfaceKHR* surface) override {
    const std::string device = DeviceName(physical);
    CVBAR_ASSIGN_OR_RETURN(const std::vector<VkDisplayPropertiesKHR> displays, Displays(physical));
    if (displays.empty())
      return Unavailable("direct mode: Vulkan device '" + device +
                         "' drives no display through VK_KHR_display (Mesa lavapipe has none; "
                         "radv, anv and NVIDIA do)");
    const VkDisplayPropertiesKHR* chosen = nullptr;
    std::string names;
    for (const VkDisplayPropertiesKHR& d : displays) {
      const std::string name = d.displayName != nullptr ? d.displayName : "";
      names += (names.empty() ? "" : ", ") + name;
      if (chosen == nullptr && name.find(placement_.screen) != std::string::npos) chosen = &d;
    }
    if (chosen == nullptr)
      return NotFound("direct mode: no display named '" + placement_.screen + "' on '" + device +
                      "' (displays: " + names + ")");
    CVBAR_RETURN_IF_ERROR(Acquire(instance, physical, chosen->display));
    CVBAR_ASSIGN_OR_RETURN(const VkDisplayModeKHR mode, PickMode(physical, chosen->display));
    CVBAR_ASSIGN_OR_RETURN(const uint32_t plane, PickPlane(physical, chosen->display));

    VkDisplaySurfaceCreateInfoKHR info{};
    info.sType = VK_STRUCTURE_TYPE_DISPLAY_SURFACE_CREATE_INFO_KHR;
    info.displayMode = mode;
    info.planeIndex = plane;
    info.planeStackIndex = plane_stack_index_;
    info.transform = VK_SURFACE_TRANSFORM_IDENTITY_BIT_KHR;
    info.alphaMode = VK_DISPLAY_PLANE_ALPHA_OPAQUE_BIT_KHR;
    info.globalAlpha = 1.0f;
    info.imageExtent = {uint32_t(placement_.width), uint32_t(placement_.height)};
    CVBAR_VK_RETURN_IF_ERROR(vkCreateDisplayPlaneSurfaceKHR(instance, &info, nullptr, surface));
    return OkStatus();
  }

  WindowEvents Poll() override { return {}; }
  int64_t refresh_period_ns() const override { return refresh_period_ns_; }

 private:
  Status Acquire(VkInstance instance, VkPhysicalDevice physical, VkDisplayKHR display) {
    if (options_.acquire == DirectAcquire::kXlib) {
      x_display_ = XOpenDisplay(nullptr);
      if (x_display_ == nullptr)
        return Unavailable("direct mode: cannot open the X display to take the output from");
      auto acquire = reinterpret_cast<PFN_vkAcquireXlibDisplayEXT>(
          vkGetInstanceProcAddr(instance, "vkAcquireXlibDisplayEXT"));
      if (acquire == nullptr) return Unavailable("direct mode: no vkAcquireXlibDisplayEXT");
      CVBAR_VK_RETURN_IF_ERROR(acquire(physical, x_display_, display));
    } else if (options_.acquire == DirectAcquire::kDrm) {
      drm_fd_ = open(options_.drm_device.c_str(), O_RDWR | O_CLOEXEC);
      if (drm_fd_ < 0)
        return Unavailable("direct mode: cannot open " + options_.drm_device + ": " +
                           std::strerror(errno));
      auto acquire = reinterpret_cast<PFN_vkAcquireDrmDisplayEXT>(
          vkGetInstanceProcAddr(instance, "vkAcquireDrmDisplayEXT"));
      if (acquire == nullptr) return Unavailable("direct mode: no vkAcquireDrmDisplayEXT");
      CVBAR_VK_RETURN_IF_ERROR(acquire(physical, drm_fd_, display));
    }
    return OkStatus();
  }

  Result<VkDisplayModeKHR> PickMode(VkPhysicalDevice physical, VkDisplayKHR display) {
    uint32_t n = 0;
    CVBAR_VK_RETURN_IF_ERROR(vkGetDisplayModePropertiesKHR(physical, display, &n, nullptr));
    std::vector<VkDisplayModePropertiesKHR> modes(n);
    CVBAR_VK_RETURN_IF_ERROR(vkGetDisplayModePropertiesKHR(physical, display, &n, modes.data()));
    if (n == 0) return Unavailable("direct mode: the display has no modes");
    const VkDisplayModePropertiesKHR* best = &modes[0];
    for (const VkDisplayModePropertiesKHR& m : modes) {
      const VkExtent2D e = m.parameters.visibleRegion;
      const bool size = int(e.width) == placement_.width && int(e.height) == placement_.height;
      const bool best_size = int(best->parameters.visibleRegion.width) == placement_.width &&
                             int(best->parameters.visibleRegion.height) == placement_.height;
      if ((size && !best_size) ||
          (size == best_size && m.parameters.refreshRate > best->parameters.refreshRate))
        best = &m;
    }
    placement_.width = int(best->parameters.visibleRegion.width);
    placement_.height = int(best->parameters.visibleRegion.height);
    // refreshRate is in millihertz.
    if (best->parameters.refreshRate > 0)
      refresh_period_ns_ = std::llround(1e12 / best->parameters.refreshRate);
    return best->displayMode;
  }

  Result<uint32_t> PickPlane(VkPhysicalDevice physical, VkDisplayKHR display) {
    uint32_t n = 0;
    CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceDisplayPlanePropertiesKHR(physical, &n, nullptr));
    std::vector<VkDisplayPlanePropertiesKHR> planes(n);
    CVBAR_VK_RETURN_IF_ERROR(
        vkGetPhysicalDeviceDisplayPlanePropertiesKHR(physical, &n, planes.data()));
    for (uint32_t p = 0; p < n; ++p) {
      uint32_t count = 0;
      CVBAR_VK_RETURN_IF_ERROR(vkGetDisplayPlaneSupportedDisplaysKHR(physical, p, &count, nullptr));
      std::vector<VkDisplayKHR> supported(count);
      CVBAR_VK_RETURN_IF_ERROR(
          vkGetDisplayPlaneSupportedDisplaysKHR(physical, p, &count, supported.data()));
      for (VkDisplayKHR d : supported) {
        if (d != display) continue;
        plane_stack_index_ = planes[p].currentStackIndex;
        return p;
      }
    }
    return Unavailable("direct mode: no display plane can show the display");
  }

  WindowPlacement placement_;
  DirectDisplayOptions options_;
  Display* x_display_ = nullptr;
  int drm_fd_ = -1;
  uint32_t plane_stack_index_ = 0;
  int64_t refresh_period_ns_ = 0;
};

}  // namespace

Result<DirectAcquire> ParseDirectAcquire(const std::string& text) {
  if (text == "none") return DirectAcquire::kNone;
  if (text == "xlib") return DirectAcquire::kXlib;
  if (text == "drm") return DirectAcquire::kDrm;
  return InvalidArgument("'" + text + "' is not none|xlib|drm");
}

Result<std::unique_ptr<DisplayWindow>> OpenDirectDisplay(const WindowPlacement& placement,
                                                         const DirectDisplayOptions& options) {
  WindowPlacement p = placement;
  if (p.width == 0 && p.height == 0) p.width = p.height = 1;  // the preferred mode decides
  CVBAR_RETURN_IF_ERROR(p.Check());
  return std::unique_ptr<DisplayWindow>(new DirectDisplay(p, options));
}

Result<std::vector<DirectDisplayInfo>> ListDirectDisplays(VkPhysicalDevice physical) {
  CVBAR_ASSIGN_OR_RETURN(const std::vector<VkDisplayPropertiesKHR> displays, Displays(physical));
  std::vector<DirectDisplayInfo> out;
  for (const VkDisplayPropertiesKHR& d : displays) {
    DirectDisplayInfo info;
    info.name = d.displayName != nullptr ? d.displayName : "";
    info.width = int(d.physicalResolution.width);
    info.height = int(d.physicalResolution.height);
    uint32_t n = 0;
    if (vkGetDisplayModePropertiesKHR(physical, d.display, &n, nullptr) == VK_SUCCESS && n > 0) {
      std::vector<VkDisplayModePropertiesKHR> modes(n);
      if (vkGetDisplayModePropertiesKHR(physical, d.display, &n, modes.data()) == VK_SUCCESS)
        info.refresh_hz = modes[0].parameters.refreshRate / 1000.0;
    }
    out.push_back(std::move(info));
  }
  return out;
}

}  // namespace cvbar
