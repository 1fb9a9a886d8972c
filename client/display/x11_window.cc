// X11 windows through xcb, RandR outputs and Present completions (x11_window.h).
#include "client/display/x11_window.h"

#include <xcb/present.h>
#include <xcb/randr.h>
#include <xcb/xcb.h>
// After xcb.h: the platform header needs its types.
#include <vulkan/vulkan_xcb.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <utility>

#include "client/gpu/vulkan_check.h"
#include "server/base/clock.h"

namespace cvbar {
namespace {

// Frees what xcb's replies and events allocate.
struct FreeDeleter {
  void operator()(void* p) const { std::free(p); }
};
template <typename T>
using XcbPtr = std::unique_ptr<T, FreeDeleter>;

std::string DisplayLabel(const std::string& name) {
  if (!name.empty()) return name;
  const char* env = std::getenv("DISPLAY");
  return env != nullptr && *env != '\0' ? env : "(unset)";
}

Result<xcb_connection_t*> Connect(const std::string& display_name, int* screen_index) {
  xcb_connection_t* c =
      xcb_connect(display_name.empty() ? nullptr : display_name.c_str(), screen_index);
  if (xcb_connection_has_error(c) != 0) {
    xcb_disconnect(c);
    return Unavailable("cannot open X display '" + DisplayLabel(display_name) +
                       "' ($DISPLAY); is an X server (or Xvfb) running?");
  }
  return c;
}

xcb_screen_t* ScreenOf(xcb_connection_t* c, int index) {
  xcb_screen_iterator_t it = xcb_setup_roots_iterator(xcb_get_setup(c));
  for (int i = 0; i < index && it.rem > 0; ++i) xcb_screen_next(&it);
  return it.data;
}

xcb_atom_t Atom(xcb_connection_t* c, const char* name) {
  XcbPtr<xcb_intern_atom_reply_t> r(xcb_intern_atom_reply(
      c, xcb_intern_atom(c, 0, static_cast<uint16_t>(std::strlen(name)), name), nullptr));
  return r ? r->atom : xcb_atom_t(XCB_ATOM_NONE);
}

double RefreshHz(const xcb_randr_mode_info_t& m) {
  const double dots = double(m.htotal) * double(m.vtotal);
  return dots > 0 ? double(m.dot_clock) / dots : 0;
}

std::vector<X11Output> QueryOutputs(xcb_connection_t* c, xcb_window_t root) {
  std::vector<X11Output> outputs;
  const xcb_query_extension_reply_t* randr = xcb_get_extension_data(c, &xcb_randr_id);
  if (randr == nullptr || !randr->present) return outputs;
  XcbPtr<xcb_randr_get_screen_resources_current_reply_t> res(
      xcb_randr_get_screen_resources_current_reply(
          c, xcb_randr_get_screen_resources_current(c, root), nullptr));
  if (!res) return outputs;
  const xcb_randr_output_t* ids = xcb_randr_get_screen_resources_current_outputs(res.get());
  const int n = xcb_randr_get_screen_resources_current_outputs_length(res.get());
  const xcb_randr_mode_info_t* modes = xcb_randr_get_screen_resources_current_modes(res.get());
  const int n_modes = xcb_randr_get_screen_resources_current_modes_length(res.get());
  for (int i = 0; i < n; ++i) {
    XcbPtr<xcb_randr_get_output_info_reply_t> info(xcb_randr_get_output_info_reply(
        c, xcb_randr_get_output_info(c, ids[i], res->config_timestamp), nullptr));
    if (!info) continue;
    X11Output o;
    o.name.assign(reinterpret_cast<const char*>(xcb_randr_get_output_info_name(info.get())),
                  xcb_randr_get_output_info_name_length(info.get()));
    o.connected = info->connection == XCB_RANDR_CONNECTION_CONNECTED;
    if (info->crtc != XCB_NONE) {
      XcbPtr<xcb_randr_get_crtc_info_reply_t> crtc(xcb_randr_get_crtc_info_reply(
          c, xcb_randr_get_crtc_info(c, info->crtc, res->config_timestamp), nullptr));
      if (crtc && crtc->mode != XCB_NONE) {
        o.active = true;
        o.x = crtc->x;
        o.y = crtc->y;
        o.width = crtc->width;
        o.height = crtc->height;
        for (int m = 0; m < n_modes; ++m) {
          if (modes[m].id == crtc->mode) o.refresh_hz = RefreshHz(modes[m]);
        }
      }
    }
    outputs.push_back(std::move(o));
  }
  return outputs;
}

class X11Window final : public DisplayWindow {
 public:
  X11Window(xcb_connection_t* c, WindowPlacement placement)
      : c_(c), placement_(std::move(placement)) {}
  ~X11Window() override {
    if (window_ != XCB_NONE) xcb_destroy_window(c_, window_);
    xcb_flush(c_);
    xcb_disconnect(c_);
  }

  Status Open(int screen_index) {
    xcb_screen_t* screen = ScreenOf(c_, screen_index);
    if (screen == nullptr)
      return Unavailable("X display has no screen " + std::to_string(screen_index));
    if (!placement_.screen.empty()) CVBAR_RETURN_IF_ERROR(PlaceOnOutput(screen->root));
    CVBAR_RETURN_IF_ERROR(placement_.Check());
    window_ = xcb_generate_id(c_);
    const uint32_t mask = XCB_CW_BACK_PIXEL | XCB_CW_EVENT_MASK;
    const uint32_t values[] = {screen->black_pixel,
                               XCB_EVENT_MASK_STRUCTURE_NOTIFY | XCB_EVENT_MASK_EXPOSURE};
    xcb_create_window(c_, XCB_COPY_FROM_PARENT, window_, screen->root,
                      static_cast<int16_t>(placement_.x), static_cast<int16_t>(placement_.y),
                      static_cast<uint16_t>(placement_.width),
                      static_cast<uint16_t>(placement_.height), 0, XCB_WINDOW_CLASS_INPUT_OUTPUT,
                      screen->root_visual, mask, values);
    SetProperties();
    SelectPresentEvents();
    xcb_map_window(c_, window_);
    xcb_flush(c_);
    return WaitMapped();
  }

  DisplayBackend backend() const override { return DisplayBackend::kX11; }
  const WindowPlacement& placement() const override { return placement_; }
  std::vector<const char*> InstanceExtensions() const override {
    return {VK_KHR_SURFACE_EXTENSION_NAME, VK_KHR_XCB_SURFACE_EXTENSION_NAME};
  }
  Status CreateSurface(VkInstance instance, VkPhysicalDevice, VkSurfaceKHR* surface) override {
    VkXcbSurfaceCreateInfoKHR info{};
    info.sType = VK_STRUCTURE_TYPE_XCB_SURFACE_CREATE_INFO_KHR;
    info.connection = c_;
    info.window = window_;
    CVBAR_VK_RETURN_IF_ERROR(vkCreateXcbSurfaceKHR(instance, &info, nullptr, surface));
    return OkStatus();
  }
  WindowEvents Poll() override {
    WindowEvents events;
    while (xcb_generic_event_t* raw = xcb_poll_for_event(c_))
      Handle(XcbPtr<xcb_generic_event_t>(raw), &events);
    if (xcb_connection_has_error(c_) != 0) {
      events.lost = true;
      events.why = "the X server connection was lost";
    }
    return events;
  }
  std::vector<PresentCompletion> TakePresentCompletions() override {
    Poll();  // the events may still be in the socket
    return std::exchange(completions_, {});
  }
  int64_t refresh_period_ns() const override { return refresh_period_ns_; }

 private:
  Status PlaceOnOutput(xcb_window_t root) {
    const std::vector<X11Output> outputs = QueryOutputs(c_, root);
    std::string names;
    for (const X11Output& o : outputs) {
      if (o.name == placement_.screen && o.active) {
        placement_.x = o.x;
        placement_.y = o.y;
        placement_.width = o.width;
        placement_.height = o.height;
        refresh_period_ns_ = o.refresh_hz > 0 ? std::llround(1e9 / o.refresh_hz) : 0;
        fullscreen_ = true;
        return OkStatus();
      }
      if (o.active) names += (names.empty() ? "" : ", ") + o.name;
    }
    return NotFound("X output '" + placement_.screen + "' is not an active RandR output (active: " +
                    (names.empty() ? "none" : names) + ")");
  }

  void SetProperties() {
    const std::string& title = placement_.title;
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, XCB_ATOM_WM_NAME, XCB_ATOM_STRING, 8,
                        static_cast<uint32_t>(title.size()), title.data());
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, Atom(c_, "_NET_WM_NAME"),
                        Atom(c_, "UTF8_STRING"), 8, static_cast<uint32_t>(title.size()),
                        title.data());
    wm_protocols_ = Atom(c_, "WM_PROTOCOLS");
    wm_delete_ = Atom(c_, "WM_DELETE_WINDOW");
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, wm_protocols_, XCB_ATOM_ATOM, 32, 1,
                        &wm_delete_);
    // No decorations: flags = MWM_HINTS_DECORATIONS, decorations = 0.
    const uint32_t motif[5] = {2, 0, 0, 0, 0};
    const xcb_atom_t motif_atom = Atom(c_, "_MOTIF_WM_HINTS");
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, motif_atom, motif_atom, 32, 5, motif);
    // WM_NORMAL_HINTS: user-specified position and size, fixed size.
    uint32_t hints[18] = {};
    hints[0] = 1 | 2 | 16 | 32;  // USPosition | USSize | PMinSize | PMaxSize
    hints[1] = uint32_t(placement_.x);
    hints[2] = uint32_t(placement_.y);
    hints[3] = hints[5] = hints[7] = uint32_t(placement_.width);
    hints[4] = hints[6] = hints[8] = uint32_t(placement_.height);
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, XCB_ATOM_WM_NORMAL_HINTS,
                        XCB_ATOM_WM_SIZE_HINTS, 32, 18, hints);
    if (fullscreen_) {
      const xcb_atom_t state = Atom(c_, "_NET_WM_STATE_FULLSCREEN");
      xcb_change_property(c_, XCB_PROP_MODE_REPLACE, window_, Atom(c_, "_NET_WM_STATE"),
                          XCB_ATOM_ATOM, 32, 1, &state);
    }
  }

  void SelectPresentEvents() {
    const xcb_query_extension_reply_t* present = xcb_get_extension_data(c_, &xcb_present_id);
    if (present == nullptr || !present->present) return;
    present_opcode_ = present->major_opcode;
    xcb_present_select_input(c_, xcb_generate_id(c_), window_,
                             XCB_PRESENT_EVENT_MASK_COMPLETE_NOTIFY);
  }

  Status WaitMapped() {
    const int64_t deadline = MonotonicNowNs() + 2'000'000'000;
    WindowEvents ignored;
    while (!mapped_) {
      if (xcb_generic_event_t* raw = xcb_poll_for_event(c_)) {
        Handle(XcbPtr<xcb_generic_event_t>(raw), &ignored);
        continue;
      }
      if (xcb_connection_has_error(c_) != 0) return Unavailable("the X server connection was lost");
      if (MonotonicNowNs() > deadline)
        return Unavailable("X window '" + placement_.title + "' was not mapped within 2 s");
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return OkStatus();
  }

  void Handle(XcbPtr<xcb_generic_event_t> e, WindowEvents* events) {
    switch (e->response_type & 0x7f) {
      case XCB_MAP_NOTIFY:
        mapped_ = true;
        break;
      case XCB_CONFIGURE_NOTIFY: {
        const auto* ce = reinterpret_cast<const xcb_configure_notify_event_t*>(e.get());
        if (ce->window != window_) break;
        if (ce->width != placement_.width || ce->height != placement_.height) {
          placement_.width = ce->width;
          placement_.height = ce->height;
          events->resized = true;
        }
        break;
      }
      case XCB_CLIENT_MESSAGE: {
        const auto* cm = reinterpret_cast<const xcb_client_message_event_t*>(e.get());
        if (cm->type == wm_protocols_ && cm->data.data32[0] == wm_delete_)
          events->close_requested = true;
        break;
      }
      case XCB_DESTROY_NOTIFY:
        events->close_requested = true;
        events->why = "the window was destroyed";
        window_ = XCB_NONE;
        break;
      case XCB_GE_GENERIC: {
        const auto* ge = reinterpret_cast<const xcb_ge_generic_event_t*>(e.get());
        if (ge->extension != present_opcode_ || ge->event_type != XCB_PRESENT_EVENT_COMPLETE_NOTIFY)
          break;
        const auto* pc = reinterpret_cast<const xcb_present_complete_notify_event_t*>(e.get());
        if (pc->kind != XCB_PRESENT_COMPLETE_KIND_PIXMAP) break;
        PresentCompletion done;
        done.serial = ++completed_;
        done.monotonic_ns = int64_t(pc->ust) * 1000;
        done.msc = pc->msc;
        done.skipped = pc->mode == XCB_PRESENT_COMPLETE_MODE_SKIP;
        completions_.push_back(done);
        break;
      }
      default:
        break;
    }
  }

  xcb_connection_t* c_;
  WindowPlacement placement_;
  xcb_window_t window_ = XCB_NONE;
  xcb_atom_t wm_protocols_ = XCB_ATOM_NONE, wm_delete_ = XCB_ATOM_NONE;
  uint8_t present_opcode_ = 0;
  bool fullscreen_ = false;
  bool mapped_ = false;
  int64_t refresh_period_ns_ = 0;
  uint64_t completed_ = 0;
  std::vector<PresentCompletion> completions_;
};

}  // namespace

Result<std::unique_ptr<DisplayWindow>> OpenX11Window(const WindowPlacement& placement,
                                                     const std::string& display_name) {
  if (placement.screen.empty()) CVBAR_RETURN_IF_ERROR(placement.Check());
  int screen_index = 0;
  CVBAR_ASSIGN_OR_RETURN(xcb_connection_t * c, Connect(display_name, &screen_index));
  auto window = std::make_unique<X11Window>(c, placement);
  CVBAR_RETURN_IF_ERROR(window->Open(screen_index));
  return std::unique_ptr<DisplayWindow>(std::move(window));
}

Result<std::vector<X11Output>> ListX11Outputs(const std::string& display_name) {
  int screen_index = 0;
  CVBAR_ASSIGN_OR_RETURN(xcb_connection_t * c, Connect(display_name, &screen_index));
  std::vector<X11Output> outputs;
  if (xcb_screen_t* screen = ScreenOf(c, screen_index)) outputs = QueryOutputs(c, screen->root);
  xcb_disconnect(c);
  return outputs;
}

}  // namespace cvbar
