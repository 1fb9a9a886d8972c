// The Wayland toplevel window and the output listing (wayland_window.h).
#include "client/display/wayland_window.h"

#include <wayland-client.h>
// After wayland-client.h: the Wayland WSI types need wl_display and wl_surface.
#include <vulkan/vulkan_wayland.h>

#include <cstdio>
#include <utility>

#include "client/display/wayland_connection.h"
#include "client/gpu/vulkan_check.h"
#include "xdg-shell-client-protocol.h"

namespace cvbar {
namespace {

class WaylandWindow final : public DisplayWindow {
 public:
  static Result<std::unique_ptr<DisplayWindow>> Open(const WindowPlacement& placement);
  ~WaylandWindow() override;

  DisplayBackend backend() const override { return DisplayBackend::kWayland; }
  const WindowPlacement& placement() const override { return placement_; }
  std::vector<const char*> InstanceExtensions() const override {
    return {VK_KHR_SURFACE_EXTENSION_NAME, VK_KHR_WAYLAND_SURFACE_EXTENSION_NAME};
  }
  Status CreateSurface(VkInstance instance, VkPhysicalDevice physical,
                       VkSurfaceKHR* surface) override;
  WindowEvents Poll() override;
  int64_t refresh_period_ns() const override;

 private:
  WaylandWindow() = default;
  static void OnToplevelConfigure(void* data, xdg_toplevel*, int32_t width, int32_t height,
                                  wl_array* states);
  static void OnToplevelClose(void* data, xdg_toplevel*);
  static void OnSurfaceConfigure(void* data, xdg_surface* surface, uint32_t serial);
  static void OnEnter(void* data, wl_surface*, wl_output* output);
  static void OnLeave(void* data, wl_surface*, wl_output* output);

  std::unique_ptr<WaylandConnection> connection_;  // destroyed last
  wl_surface* surface_ = nullptr;
  xdg_surface* xdg_surface_ = nullptr;
  xdg_toplevel* toplevel_ = nullptr;
  WindowPlacement placement_;
  wl_output* on_output_ = nullptr;  // the output the surface is on, for the refresh rate
  int configured_width_ = 0, configured_height_ = 0;  // the pending toplevel configure
  bool configured_ = false;                           // the first configure came
  bool resized_ = false, close_requested_ = false;    // since the last Poll()
};

WaylandWindow::~WaylandWindow() {
  if (toplevel_) xdg_toplevel_destroy(toplevel_);
  if (xdg_surface_) xdg_surface_destroy(xdg_surface_);
  if (surface_) wl_surface_destroy(surface_);
  // Sends the destroys before the connection closes (harmless when it broke).
  if (connection_) wl_display_flush(connection_->display());
}

Result<std::unique_ptr<DisplayWindow>> WaylandWindow::Open(const WindowPlacement& placement) {
  // A fullscreen window takes its size from the output, so only a window
  // of its own size needs one.
  if (placement.screen.empty()) CVBAR_RETURN_IF_ERROR(placement.Check());
  std::unique_ptr<WaylandWindow> w(new WaylandWindow);
  CVBAR_ASSIGN_OR_RETURN(w->connection_, WaylandConnection::Open());
  w->placement_ = placement;

  const WaylandOutputState* target = nullptr;
  if (!placement.screen.empty()) {
    std::string names;
    for (const auto& o : w->connection_->outputs()) {
      if (o->info.name == placement.screen) target = o.get();
      names += (names.empty() ? "" : ", ") + (o->info.name.empty() ? "(unnamed)" : o->info.name);
    }
    if (target == nullptr) {
      return NotFound("no Wayland output '" + placement.screen +
                      "' (outputs: " + (names.empty() ? "none" : names) + ")");
    }
    w->placement_.x = target->info.x;
    w->placement_.y = target->info.y;
    w->placement_.width = target->info.width;
    w->placement_.height = target->info.height;
    w->on_output_ = target->proxy;
  }

  static const wl_surface_listener kSurfaceListener = {.enter = OnEnter, .leave = OnLeave};
  static const xdg_surface_listener kXdgSurfaceListener = {.configure = OnSurfaceConfigure};
  // configure_bounds and wm_capabilities come only with xdg_wm_base 4 and 5.
  static const xdg_toplevel_listener kToplevelListener = {
      .configure = OnToplevelConfigure,
      .close = OnToplevelClose,
      .configure_bounds = [](void*, xdg_toplevel*, int32_t, int32_t) {},
      .wm_capabilities = [](void*, xdg_toplevel*, wl_array*) {}};
  w->surface_ = wl_compositor_create_surface(w->connection_->compositor());
  wl_surface_add_listener(w->surface_, &kSurfaceListener, w.get());
  w->xdg_surface_ = xdg_wm_base_get_xdg_surface(w->connection_->wm_base(), w->surface_);
  xdg_surface_add_listener(w->xdg_surface_, &kXdgSurfaceListener, w.get());
  w->toplevel_ = xdg_surface_get_toplevel(w->xdg_surface_);
  xdg_toplevel_add_listener(w->toplevel_, &kToplevelListener, w.get());
  xdg_toplevel_set_title(w->toplevel_, placement.title.c_str());
  xdg_toplevel_set_app_id(w->toplevel_, "cvbar-render");
  if (target) xdg_toplevel_set_fullscreen(w->toplevel_, target->proxy);
  // The initial commit, without a buffer, asks for the first configure.
  wl_surface_commit(w->surface_);
  WaylandWindow* raw = w.get();
  CVBAR_RETURN_IF_ERROR(w->connection_->DispatchUntil(
      [raw] { return raw->configured_; }, WaylandConnection::kTimeoutMs,
      "first configure of the Wayland window '" + placement.title + "'"));
  w->resized_ = false;  // the swapchain is made after this, at the configured size
  return std::unique_ptr<DisplayWindow>(std::move(w));
}

void WaylandWindow::OnToplevelConfigure(void* data, xdg_toplevel*, int32_t width, int32_t height,
                                        wl_array*) {
  auto* w = static_cast<WaylandWindow*>(data);
  w->configured_width_ = width;
  w->configured_height_ = height;
}

void WaylandWindow::OnToplevelClose(void* data, xdg_toplevel*) {
  static_cast<WaylandWindow*>(data)->close_requested_ = true;
}

// The configure sequence ends here: its toplevel size (0: the client's
// choice, the placement's) applies from the next commit, the next present.
void WaylandWindow::OnSurfaceConfigure(void* data, xdg_surface* surface, uint32_t serial) {
  auto* w = static_cast<WaylandWindow*>(data);
  xdg_surface_ack_configure(surface, serial);
  if (w->configured_width_ > 0 && w->configured_height_ > 0 &&
      (w->configured_width_ != w->placement_.width ||
       w->configured_height_ != w->placement_.height)) {
    w->placement_.width = w->configured_width_;
    w->placement_.height = w->configured_height_;
    w->resized_ = true;
  }
  w->configured_ = true;
}

void WaylandWindow::OnEnter(void* data, wl_surface*, wl_output* output) {
  static_cast<WaylandWindow*>(data)->on_output_ = output;
}

void WaylandWindow::OnLeave(void* data, wl_surface*, wl_output* output) {
  auto* w = static_cast<WaylandWindow*>(data);
  if (w->on_output_ == output) w->on_output_ = nullptr;
}

Status WaylandWindow::CreateSurface(VkInstance instance, VkPhysicalDevice physical,
                                    VkSurfaceKHR* surface) {
  auto create = reinterpret_cast<PFN_vkCreateWaylandSurfaceKHR>(
      vkGetInstanceProcAddr(instance, "vkCreateWaylandSurfaceKHR"));
  if (create == nullptr) {
    return Unavailable(
        "vkCreateWaylandSurfaceKHR: the Vulkan instance has no VK_KHR_wayland_surface");
  }
  if (physical != VK_NULL_HANDLE) {
    auto supported = reinterpret_cast<PFN_vkGetPhysicalDeviceWaylandPresentationSupportKHR>(
        vkGetInstanceProcAddr(instance, "vkGetPhysicalDeviceWaylandPresentationSupportKHR"));
    uint32_t families = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(physical, &families, nullptr);
    bool any = false;
    for (uint32_t i = 0; supported && i < families && !any; ++i)
      any = supported(physical, i, connection_->display()) == VK_TRUE;
    if (!any) {
      VkPhysicalDeviceProperties props;
      vkGetPhysicalDeviceProperties(physical, &props);
      return Unavailable(std::string("Vulkan device ") + props.deviceName +
                         " cannot present to Wayland (" + connection_->where() + ")");
    }
  }
  VkWaylandSurfaceCreateInfoKHR info{};
  info.sType = VK_STRUCTURE_TYPE_WAYLAND_SURFACE_CREATE_INFO_KHR;
  info.display = connection_->display();
  info.surface = surface_;
  const VkResult r = create(instance, &info, nullptr, surface);
  if (r != VK_SUCCESS) {
    const char* name = VkResultName(r);
    return Unavailable(std::string("vkCreateWaylandSurfaceKHR: ") +
                       (name ? name : std::to_string(r).c_str()));
  }
  return OkStatus();
}

WindowEvents WaylandWindow::Poll() {
  connection_->DispatchNonBlocking();
  WindowEvents events;
  events.resized = std::exchange(resized_, false);
  events.close_requested = std::exchange(close_requested_, false);
  if (Status error = connection_->Error(); !error.ok()) {
    events.lost = true;
    events.close_requested = true;  // the window went away with the connection
    events.why = error.message();
  }
  return events;
}

int64_t WaylandWindow::refresh_period_ns() const {
  const WaylandOutputState* output = connection_->FindOutput(on_output_);
  if (output == nullptr || output->info.refresh_mhz <= 0) return 0;
  return static_cast<int64_t>(1e12 / output->info.refresh_mhz);
}

}  // namespace

Result<std::unique_ptr<DisplayWindow>> OpenWaylandWindow(const WindowPlacement& placement) {
  return WaylandWindow::Open(placement);
}

Result<std::vector<WaylandOutput>> ListWaylandOutputs() {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<WaylandConnection> connection, WaylandConnection::Open());
  std::vector<WaylandOutput> outputs;
  for (const auto& o : connection->outputs()) outputs.push_back(o->info);
  return outputs;
}

std::string FormatWaylandOutputs(const std::vector<WaylandOutput>& outputs) {
  std::string text;
  for (const WaylandOutput& o : outputs) {
    char mode[96];
    std::snprintf(mode, sizeof(mode), "%dx%d%+d%+d @ %.3f Hz", o.width, o.height, o.x, o.y,
                  o.refresh_mhz / 1000.0);
    text += (o.name.empty() ? "(unnamed)" : o.name) + ": " + o.description + ", " + mode + "\n";
  }
  return text;
}

}  // namespace cvbar
