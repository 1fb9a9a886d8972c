// WaylandConnection: one client connection to a Wayland compositor, the
// globals cvbar binds on it and the outputs it announced -- what the Wayland
// window (wayland_window.h) and the output listing share. Internal to
// client/display: it hands out raw libwayland proxies.
//
// Nothing here blocks without a bound: the connection is made on a socket
// (no wait), and every wait for the compositor (a roundtrip, the first
// configure) polls the socket with a deadline, so a hung compositor gives a
// one-line kDeadlineExceeded instead of a hang.
//
//   Result<std::unique_ptr<WaylandConnection>> c = WaylandConnection::Open();
//   (*c)->outputs();  // names, modes, positions after Open()
//
// Output names come from wl_output version 4 (libwayland 1.21 and newer
// compositors) or, where the compositor offers an older wl_output (weston 10
// of Debian 12 offers version 3), from zxdg_output_manager_v1.
#pragma once

#include <wayland-client.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "client/display/wayland_window.h"
#include "server/base/status.h"

struct xdg_wm_base;
struct zxdg_output_manager_v1;
struct zxdg_output_v1;

namespace cvbar {

// One wl_output and what the compositor said about it.
struct WaylandOutputState {
  uint32_t global_name = 0;  // the registry's name of the global
  wl_output* proxy = nullptr;
  zxdg_output_v1* xdg_output = nullptr;
  bool name_from_wl_output = false;  // v4 name: preferred over xdg_output's
  WaylandOutput info;
};

class WaylandConnection {
 public:
  // Connects to $WAYLAND_DISPLAY (libwayland's rules: "wayland-0" when unset,
  // a relative name under $XDG_RUNTIME_DIR) and binds wl_compositor,
  // xdg_wm_base (pings answered), every wl_output, and
  // zxdg_output_manager_v1 when offered; waits (bounded) until the outputs
  // are described. kUnavailable "no Wayland compositor: WAYLAND_DISPLAY=...
  // (socket ...): ..." when none answers; kUnavailable naming the missing
  // global when the compositor lacks wl_compositor or xdg_wm_base.
  static Result<std::unique_ptr<WaylandConnection>> Open();
  ~WaylandConnection();
  WaylandConnection(const WaylandConnection&) = delete;
  WaylandConnection& operator=(const WaylandConnection&) = delete;

  wl_display* display() const { return display_; }
  wl_compositor* compositor() const { return compositor_; }
  xdg_wm_base* wm_base() const { return wm_base_; }
  const std::vector<std::unique_ptr<WaylandOutputState>>& outputs() const { return outputs_; }
  // The output whose proxy is `output`, or nullptr.
  const WaylandOutputState* FindOutput(const wl_output* output) const;
  // "WAYLAND_DISPLAY=wayland-1 (socket /run/user/1000/wayland-1)".
  const std::string& where() const { return where_; }

  // Dispatches events until `done()` holds, waiting on the socket at most
  // `timeout_ms` in all. kDeadlineExceeded "<what>: no answer from the
  // compositor in N ms"; kUnavailable when the connection breaks (Error()).
  Status DispatchUntil(const std::function<bool()>& done, int timeout_ms, const std::string& what);
  // A wl_display.sync roundtrip through DispatchUntil.
  Status Roundtrip(int timeout_ms, const std::string& what);
  // Dispatches what is queued and reads what the socket holds now; never
  // waits. Flushes requests written since the last call.
  void DispatchNonBlocking();
  // OK while the connection works; else kUnavailable "Wayland connection
  // (WAYLAND_DISPLAY=...) lost: Broken pipe" or the protocol error.
  Status Error() const;

  // How long DispatchUntil waits for the compositor during set-up.
  static constexpr int kTimeoutMs = 2000;

 private:
  WaylandConnection() = default;
  static void OnGlobal(void* data, wl_registry* registry, uint32_t name, const char* interface,
                       uint32_t version);
  static void OnGlobalRemove(void* data, wl_registry* registry, uint32_t name);
  void AddOutput(uint32_t name, uint32_t version);
  void AddXdgOutput(WaylandOutputState* output);

  wl_display* display_ = nullptr;
  wl_registry* registry_ = nullptr;
  wl_compositor* compositor_ = nullptr;
  xdg_wm_base* wm_base_ = nullptr;
  zxdg_output_manager_v1* xdg_output_manager_ = nullptr;
  std::vector<std::unique_ptr<WaylandOutputState>> outputs_;
  std::string where_;
};

}  // namespace cvbar
