// The Wayland connection, its globals and outputs (wayland_connection.h).
#include "client/display/wayland_connection.h"

#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>

#include "xdg-output-unstable-v1-client-protocol.h"
#include "xdg-shell-client-protocol.h"

namespace cvbar {
namespace {

// The newest versions this code handles; a compositor's older ones are bound as offered.
constexpr uint32_t kCompositorVersion = 4;
constexpr uint32_t kWmBaseVersion = 3;  // nothing of 4 (bounds) or 5 (capabilities) is used
constexpr uint32_t kOutputVersion = 4;  // name and description
constexpr uint32_t kXdgOutputManagerVersion = 3;

// Where libwayland connects, as wl_display_connect(NULL) resolves it.
std::string Where() {
  const char* name = std::getenv("WAYLAND_DISPLAY");
  std::string shown = name ? std::string("WAYLAND_DISPLAY=") + name
                           : std::string("WAYLAND_DISPLAY unset, so wayland-0");
  std::string socket_name = name ? name : "wayland-0";
  std::string socket;
  if (!socket_name.empty() && socket_name[0] == '/') {
    socket = socket_name;
  } else if (const char* dir = std::getenv("XDG_RUNTIME_DIR")) {
    socket = std::string(dir) + "/" + socket_name;
  } else {
    socket = socket_name + " in XDG_RUNTIME_DIR, which is unset";
  }
  return shown + " (socket " + socket + ")";
}

void OnPing(void*, xdg_wm_base* wm_base, uint32_t serial) { xdg_wm_base_pong(wm_base, serial); }
const xdg_wm_base_listener kWmBaseListener = {.ping = OnPing};

void OnOutputGeometry(void* data, wl_output*, int32_t x, int32_t y, int32_t, int32_t, int32_t,
                      const char* make, const char* model, int32_t) {
  auto* o = static_cast<WaylandOutputState*>(data);
  o->info.x = x;
  o->info.y = y;
  if (!o->name_from_wl_output && o->info.description.empty())
    o->info.description = std::string(make) + " " + model;
}
void OnOutputMode(void* data, wl_output*, uint32_t flags, int32_t width, int32_t height,
                  int32_t refresh) {
  if (!(flags & WL_OUTPUT_MODE_CURRENT)) return;
  auto* o = static_cast<WaylandOutputState*>(data);
  o->info.width = width;
  o->info.height = height;
  o->info.refresh_mhz = refresh;
}
void OnOutputDone(void*, wl_output*) {}
void OnOutputScale(void*, wl_output*, int32_t) {}
void OnOutputName(void* data, wl_output*, const char* name) {
  auto* o = static_cast<WaylandOutputState*>(data);
  o->info.name = name;
  o->name_from_wl_output = true;
}
void OnOutputDescription(void* data, wl_output*, const char* description) {
  static_cast<WaylandOutputState*>(data)->info.description = description;
}
const wl_output_listener kOutputListener = {
    .geometry = OnOutputGeometry,
    .mode = OnOutputMode,
    .done = OnOutputDone,
    .scale = OnOutputScale,
    .name = OnOutputName,
    .description = OnOutputDescription,
};

void OnXdgPosition(void* data, zxdg_output_v1*, int32_t x, int32_t y) {
  auto* o = static_cast<WaylandOutputState*>(data);
  o->info.x = x;
  o->info.y = y;
}
void OnXdgSize(void*, zxdg_output_v1*, int32_t, int32_t) {}
void OnXdgDone(void*, zxdg_output_v1*) {}
void OnXdgName(void* data, zxdg_output_v1*, const char* name) {
  auto* o = static_cast<WaylandOutputState*>(data);
  if (!o->name_from_wl_output) o->info.name = name;
}
void OnXdgDescription(void* data, zxdg_output_v1*, const char* description) {
  auto* o = static_cast<WaylandOutputState*>(data);
  if (!o->name_from_wl_output) o->info.description = description;
}
const zxdg_output_v1_listener kXdgOutputListener = {
    .logical_position = OnXdgPosition,
    .logical_size = OnXdgSize,
    .done = OnXdgDone,
    .name = OnXdgName,
    .description = OnXdgDescription,
};

void OnSyncDone(void* data, wl_callback*, uint32_t) { *static_cast<bool*>(data) = true; }
const wl_callback_listener kSyncListener = {.done = OnSyncDone};

void DestroyOutput(WaylandOutputState& o) {
  if (o.xdg_output) zxdg_output_v1_destroy(o.xdg_output);
  if (wl_output_get_version(o.proxy) >= WL_OUTPUT_RELEASE_SINCE_VERSION) {
    wl_output_release(o.proxy);
  } else {
    wl_output_destroy(o.proxy);
  }
}

}  // namespace

Result<std::unique_ptr<WaylandConnection>> WaylandConnection::Open() {
  std::unique_ptr<WaylandConnection> c(new WaylandConnection);
  c->where_ = Where();
  errno = 0;
  c->display_ = wl_display_connect(nullptr);
  if (c->display_ == nullptr) {
    return Unavailable("no Wayland compositor: " + c->where_ + ": " +
                       std::strerror(errno ? errno : ENOENT));
  }
  static const wl_registry_listener kRegistryListener = {.global = OnGlobal,
                                                         .global_remove = OnGlobalRemove};
  c->registry_ = wl_display_get_registry(c->display_);
  wl_registry_add_listener(c->registry_, &kRegistryListener, c.get());
  // The first roundtrip announces the globals (and binds them, in OnGlobal);
  // the second brings the outputs' descriptions.
  CVBAR_RETURN_IF_ERROR(c->Roundtrip(kTimeoutMs, "Wayland registry"));
  CVBAR_RETURN_IF_ERROR(c->Roundtrip(kTimeoutMs, "Wayland outputs"));
  if (c->compositor_ == nullptr)
    return Unavailable("Wayland compositor at " + c->where_ + " offers no wl_compositor");
  if (c->wm_base_ == nullptr)
    return Unavailable("Wayland compositor at " + c->where_ + " offers no xdg_wm_base (xdg-shell)");
  return c;
}

WaylandConnection::~WaylandConnection() {
  for (auto& o : outputs_) DestroyOutput(*o);
  if (xdg_output_manager_) zxdg_output_manager_v1_destroy(xdg_output_manager_);
  if (wm_base_) xdg_wm_base_destroy(wm_base_);
  if (compositor_) wl_compositor_destroy(compositor_);
  if (registry_) wl_registry_destroy(registry_);
  if (display_) wl_display_disconnect(display_);
}

void WaylandConnection::OnGlobal(void* data, wl_registry* registry, uint32_t name,
                                 const char* interface, uint32_t version) {
  auto* c = static_cast<WaylandConnection*>(data);
  if (std::strcmp(interface, wl_compositor_interface.name) == 0 && !c->compositor_) {
    c->compositor_ = static_cast<wl_compositor*>(wl_registry_bind(
        registry, name, &wl_compositor_interface, std::min(version, kCompositorVersion)));
  } else if (std::strcmp(interface, xdg_wm_base_interface.name) == 0 && !c->wm_base_) {
    c->wm_base_ = static_cast<xdg_wm_base*>(wl_registry_bind(registry, name, &xdg_wm_base_interface,
                                                             std::min(version, kWmBaseVersion)));
    xdg_wm_base_add_listener(c->wm_base_, &kWmBaseListener, nullptr);
  } else if (std::strcmp(interface, wl_output_interface.name) == 0) {
    c->AddOutput(name, version);
  } else if (std::strcmp(interface, zxdg_output_manager_v1_interface.name) == 0 &&
             !c->xdg_output_manager_) {
    c->xdg_output_manager_ = static_cast<zxdg_output_manager_v1*>(
        wl_registry_bind(registry, name, &zxdg_output_manager_v1_interface,
                         std::min(version, kXdgOutputManagerVersion)));
    for (auto& o : c->outputs_) c->AddXdgOutput(o.get());
  }
}

void WaylandConnection::OnGlobalRemove(void* data, wl_registry*, uint32_t name) {
  auto* c = static_cast<WaylandConnection*>(data);
  auto it = std::find_if(c->outputs_.begin(), c->outputs_.end(),
                         [name](const auto& o) { return o->global_name == name; });
  if (it == c->outputs_.end()) return;
  DestroyOutput(**it);
  c->outputs_.erase(it);
}

void WaylandConnection::AddOutput(uint32_t name, uint32_t version) {
  auto o = std::make_unique<WaylandOutputState>();
  o->global_name = name;
  o->proxy = static_cast<wl_output*>(
      wl_registry_bind(registry_, name, &wl_output_interface, std::min(version, kOutputVersion)));
  wl_output_add_listener(o->proxy, &kOutputListener, o.get());
  AddXdgOutput(o.get());
  outputs_.push_back(std::move(o));
}

void WaylandConnection::AddXdgOutput(WaylandOutputState* output) {
  if (xdg_output_manager_ == nullptr || output->xdg_output != nullptr) return;
  output->xdg_output = zxdg_output_manager_v1_get_xdg_output(xdg_output_manager_, output->proxy);
  zxdg_output_v1_add_listener(output->xdg_output, &kXdgOutputListener, output);
}

const WaylandOutputState* WaylandConnection::FindOutput(const wl_output* output) const {
  for (const auto& o : outputs_)
    if (o->proxy == output) return o.get();
  return nullptr;
}

Status WaylandConnection::Error() const {
  const int error = wl_display_get_error(display_);
  if (error == 0) return OkStatus();
  std::string why = std::strerror(error);
  if (error == EPROTO) {
    const wl_interface* interface = nullptr;
    uint32_t id = 0;
    const uint32_t code = wl_display_get_protocol_error(display_, &interface, &id);
    why = "protocol error " + std::to_string(code) + " on " + (interface ? interface->name : "?") +
          "@" + std::to_string(id);
  }
  return Unavailable("Wayland connection (" + where_ + ") lost: " + why);
}

Status WaylandConnection::DispatchUntil(const std::function<bool()>& done, int timeout_ms,
                                        const std::string& what) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  while (true) {
    CVBAR_RETURN_IF_ERROR(Error());
    // prepare_read fails while events are queued: dispatch them first.
    while (wl_display_prepare_read(display_) != 0) {
      if (wl_display_dispatch_pending(display_) < 0) return Error();
    }
    if (done()) {
      wl_display_cancel_read(display_);
      return OkStatus();
    }
    wl_display_flush(display_);
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) {
      wl_display_cancel_read(display_);
      return Status(StatusCode::kDeadlineExceeded, what + ": no answer from the compositor in " +
                                                       std::to_string(timeout_ms) + " ms");
    }
    pollfd fd{.fd = wl_display_get_fd(display_), .events = POLLIN, .revents = 0};
    const int ready = poll(&fd, 1, static_cast<int>(left));
    if (ready > 0) {
      if (wl_display_read_events(display_) < 0) return Error();
    } else {
      wl_display_cancel_read(display_);
    }
    if (wl_display_dispatch_pending(display_) < 0) return Error();
  }
}

Status WaylandConnection::Roundtrip(int timeout_ms, const std::string& what) {
  bool synced = false;
  wl_callback* callback = wl_display_sync(display_);
  wl_callback_add_listener(callback, &kSyncListener, &synced);
  Status status = DispatchUntil([&synced] { return synced; }, timeout_ms, what);
  wl_callback_destroy(callback);
  return status;
}

void WaylandConnection::DispatchNonBlocking() {
  if (wl_display_get_error(display_) != 0) return;
  while (wl_display_prepare_read(display_) != 0) {
    if (wl_display_dispatch_pending(display_) < 0) return;
  }
  wl_display_flush(display_);
  pollfd fd{.fd = wl_display_get_fd(display_), .events = POLLIN, .revents = 0};
  if (poll(&fd, 1, 0) > 0) {
    // POLLHUP or POLLERR too: the read then fails and records the error.
    wl_display_read_events(display_);
  } else {
    wl_display_cancel_read(display_);
  }
  wl_display_dispatch_pending(display_);
}

}  // namespace cvbar
