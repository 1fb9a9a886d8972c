// The Wayland backend of DisplayWindow (display_window.h): an xdg-shell
// toplevel on the compositor of $WAYLAND_DISPLAY, and the compositor's
// outputs for cvbar-render --list-displays.
//
// Placement. Wayland lets no client choose where its window goes: x and y of
// WindowPlacement are ignored and the compositor places the window. With
// `screen` set the toplevel asks to be fullscreen on the wl_output of that
// name ("HDMI-A-1", weston's "headless"); the compositor picks the size
// (normally the output's mode) and placement() then holds the output's
// position and that size. Without `screen`, the window asks for
// width x height; a compositor may still configure another size (a tiling
// one will), which placement() reports.
//
// Events (Poll): xdg_toplevel.close -> close_requested; a configure with a
// new size -> resized (placement() updated, the swapchain is recreated at
// that size); a broken connection or a protocol error -> lost, with `why`.
// Poll never blocks: it dispatches what is queued and reads only what the
// socket already holds.
//
//   Result<std::unique_ptr<DisplayWindow>> w = OpenWaylandWindow(placement);
//   // instance with (*w)->InstanceExtensions(), then:
//   CVBAR_RETURN_IF_ERROR((*w)->CreateSurface(instance, physical, &surface));
//
// The window is mapped by its first present (a toplevel without a buffer is
// not shown). No present completions (TakePresentCompletions is empty); the
// refresh period is that of the output the window is on, once the
// compositor said which (wl_surface.enter; at once when fullscreen).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/display/display_window.h"
#include "server/base/status.h"

namespace cvbar {

// Opens the toplevel and waits (at most 2 s) for its first configure.
// kUnavailable "no Wayland compositor: WAYLAND_DISPLAY=wayland-0 (socket
// /run/user/1000/wayland-0): No such file or directory" without a
// compositor; kNotFound "no Wayland output 'HDMI-1' (outputs: headless)"
// for an unknown screen; kInvalidArgument from placement.Check() (size only,
// windowed); kDeadlineExceeded when the compositor does not configure the
// window in time.
Result<std::unique_ptr<DisplayWindow>> OpenWaylandWindow(const WindowPlacement& placement);

// One output as the compositor describes it.
struct WaylandOutput {
  std::string name;           // "headless", "DP-1"; "" if the compositor names none
  std::string description;    // "weston headless" (make and model when none is given)
  int x = 0, y = 0;           // position in the compositor's space, px
  int width = 0, height = 0;  // current mode, px
  int refresh_mhz = 0;        // current mode's refresh, mHz (60000 = 60 Hz), 0 unknown
};

// Every output of the compositor of $WAYLAND_DISPLAY, in the order it
// announced them. The errors of OpenWaylandWindow's connection.
Result<std::vector<WaylandOutput>> ListWaylandOutputs();
// One line per output: "headless: weston headless, 640x480+0+0 @ 60.000 Hz".
std::string FormatWaylandOutputs(const std::vector<WaylandOutput>& outputs);

}  // namespace cvbar
