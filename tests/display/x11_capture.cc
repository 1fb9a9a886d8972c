// X11 windows and their pixels for the display tests (x11_capture.h).
#include "tests/display/x11_capture.h"

#include <xcb/xcb.h>

#include <bit>
#include <cstdlib>
#include <cstring>
#include <memory>

namespace cvbar::testing_util {
namespace {

struct FreeDeleter {
  void operator()(void* p) const { std::free(p); }
};
template <typename T>
using Reply = std::unique_ptr<T, FreeDeleter>;

// One connection for one call.
class Connection {
 public:
  static Result<std::unique_ptr<Connection>> Open(const std::string& display) {
    int screen_index = 0;
    xcb_connection_t* c = xcb_connect(display.empty() ? nullptr : display.c_str(), &screen_index);
    if (xcb_connection_has_error(c) != 0) {
      xcb_disconnect(c);
      const char* env = std::getenv("DISPLAY");
      return Unavailable("cannot open X display '" +
                         (display.empty() ? std::string(env ? env : "(unset)") : display) + "'");
    }
    xcb_screen_iterator_t it = xcb_setup_roots_iterator(xcb_get_setup(c));
    for (int i = 0; i < screen_index && it.rem > 0; ++i) xcb_screen_next(&it);
    return std::unique_ptr<Connection>(new Connection(c, it.data));
  }
  ~Connection() { xcb_disconnect(c_); }
  xcb_connection_t* c() const { return c_; }
  xcb_screen_t* screen() const { return screen_; }

  xcb_atom_t Atom(const char* name) const {
    Reply<xcb_intern_atom_reply_t> r(xcb_intern_atom_reply(
        c_, xcb_intern_atom(c_, 0, static_cast<uint16_t>(std::strlen(name)), name), nullptr));
    return r ? r->atom : xcb_atom_t(XCB_ATOM_NONE);
  }
  std::string StringProperty(xcb_window_t w, xcb_atom_t property) const {
    Reply<xcb_get_property_reply_t> r(xcb_get_property_reply(
        c_, xcb_get_property(c_, 0, w, property, XCB_GET_PROPERTY_TYPE_ANY, 0, 1024), nullptr));
    if (!r || r->format != 8) return "";
    return std::string(static_cast<const char*>(xcb_get_property_value(r.get())),
                       xcb_get_property_value_length(r.get()));
  }

 private:
  Connection(xcb_connection_t* c, xcb_screen_t* screen) : c_(c), screen_(screen) {}
  xcb_connection_t* c_;
  xcb_screen_t* screen_;
};

const xcb_visualtype_t* FindVisual(const xcb_screen_t* screen, xcb_visualid_t id) {
  for (xcb_depth_iterator_t d = xcb_screen_allowed_depths_iterator(screen); d.rem > 0;
       xcb_depth_next(&d)) {
    for (xcb_visualtype_iterator_t v = xcb_depth_visuals_iterator(d.data); v.rem > 0;
         xcb_visualtype_next(&v)) {
      if (v.data->visual_id == id) return v.data;
    }
  }
  return nullptr;
}

Result<X11TopWindow> Describe(const Connection& conn, xcb_window_t w) {
  xcb_connection_t* c = conn.c();
  Reply<xcb_get_geometry_reply_t> geometry(
      xcb_get_geometry_reply(c, xcb_get_geometry(c, w), nullptr));
  Reply<xcb_get_window_attributes_reply_t> attributes(
      xcb_get_window_attributes_reply(c, xcb_get_window_attributes(c, w), nullptr));
  Reply<xcb_translate_coordinates_reply_t> at(xcb_translate_coordinates_reply(
      c, xcb_translate_coordinates(c, w, conn.screen()->root, 0, 0), nullptr));
  if (!geometry || !attributes || !at)
    return NotFound("X window " + std::to_string(w) + " is gone");
  X11TopWindow t;
  t.id = w;
  t.title = conn.StringProperty(w, conn.Atom("_NET_WM_NAME"));
  if (t.title.empty()) t.title = conn.StringProperty(w, XCB_ATOM_WM_NAME);
  t.x = at->dst_x;
  t.y = at->dst_y;
  t.width = geometry->width;
  t.height = geometry->height;
  t.mapped = attributes->map_state == XCB_MAP_STATE_VIEWABLE;
  return t;
}

// One 8-bit channel at `mask` of a pixel value.
bool EightBits(uint32_t mask) { return std::popcount(mask) == 8; }
uint8_t Channel(uint32_t pixel, uint32_t mask) {
  return static_cast<uint8_t>((pixel & mask) >> std::countr_zero(mask));
}

}  // namespace

Result<std::vector<X11TopWindow>> ListX11Windows(const std::string& display) {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn, Connection::Open(display));
  xcb_connection_t* c = conn->c();
  Reply<xcb_query_tree_reply_t> tree(
      xcb_query_tree_reply(c, xcb_query_tree(c, conn->screen()->root), nullptr));
  if (!tree) return Unavailable("X display '" + display + "': QueryTree of the root failed");
  const xcb_window_t* children = xcb_query_tree_children(tree.get());
  std::vector<X11TopWindow> windows;
  for (int i = 0; i < xcb_query_tree_children_length(tree.get()); ++i) {
    // A window destroyed since the query is simply left out.
    if (Result<X11TopWindow> w = Describe(*conn, children[i]); w.ok()) windows.push_back(*w);
  }
  return windows;
}

Result<X11TopWindow> FindX11Window(const std::string& display, const std::string& title_part) {
  CVBAR_ASSIGN_OR_RETURN(const std::vector<X11TopWindow> windows, ListX11Windows(display));
  std::string titles;
  for (const X11TopWindow& w : windows) {
    if (!w.mapped) continue;
    if (w.title.find(title_part) != std::string::npos) return w;
    titles += (titles.empty() ? "'" : ", '") + w.title + "'";
  }
  return NotFound("no mapped X window titled '*" + title_part +
                  "*' (mapped: " + (titles.empty() ? "none" : titles) + ")");
}

Result<cv::Mat> CaptureX11Window(const std::string& display, uint32_t id) {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn, Connection::Open(display));
  xcb_connection_t* c = conn->c();
  const xcb_window_t w = id != 0 ? id : conn->screen()->root;
  Reply<xcb_get_geometry_reply_t> geometry(
      xcb_get_geometry_reply(c, xcb_get_geometry(c, w), nullptr));
  Reply<xcb_get_window_attributes_reply_t> attributes(
      xcb_get_window_attributes_reply(c, xcb_get_window_attributes(c, w), nullptr));
  if (!geometry || !attributes) return NotFound("X window " + std::to_string(w) + " is gone");
  const xcb_visualtype_t* visual = FindVisual(conn->screen(), attributes->visual);
  if (visual == nullptr || !EightBits(visual->red_mask) || !EightBits(visual->green_mask) ||
      !EightBits(visual->blue_mask))
    return Unimplemented("X window " + std::to_string(w) + ": not a visual of 8-bit channels");
  int bpp = 0, pad = 0;
  const xcb_setup_t* setup = xcb_get_setup(c);
  for (xcb_format_iterator_t f = xcb_setup_pixmap_formats_iterator(setup); f.rem > 0;
       xcb_format_next(&f)) {
    if (f.data->depth == geometry->depth) {
      bpp = f.data->bits_per_pixel;
      pad = f.data->scanline_pad;
    }
  }
  if (bpp != 24 && bpp != 32)
    return Unimplemented("X window " + std::to_string(w) + ": " + std::to_string(bpp) +
                         " bits per pixel (24 or 32 wanted)");
  const int width = geometry->width, height = geometry->height;
  xcb_generic_error_t* error = nullptr;
  Reply<xcb_get_image_reply_t> image(xcb_get_image_reply(
      c,
      xcb_get_image(c, XCB_IMAGE_FORMAT_Z_PIXMAP, w, 0, 0, uint16_t(width), uint16_t(height), ~0u),
      &error));
  if (!image) {
    const int code = error != nullptr ? error->error_code : 0;
    std::free(error);
    return NotFound("X window " + std::to_string(w) + ": GetImage failed (X error " +
                    std::to_string(code) + "; is it viewable?)");
  }
  const size_t stride = ((size_t(width) * bpp + pad - 1) / pad) * pad / 8;
  const uint8_t* data = xcb_get_image_data(image.get());
  if (size_t(xcb_get_image_data_length(image.get())) < stride * height)
    return Internal("X window " + std::to_string(w) + ": GetImage returned " +
                    std::to_string(xcb_get_image_data_length(image.get())) + " bytes for " +
                    std::to_string(width) + "x" + std::to_string(height));
  const bool lsb_first = setup->image_byte_order == XCB_IMAGE_ORDER_LSB_FIRST;
  const int bytes = bpp / 8;
  cv::Mat bgr(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    const uint8_t* row = data + y * stride;
    cv::Vec3b* out = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      const uint8_t* p = row + x * bytes;
      uint32_t pixel = 0;
      for (int b = 0; b < bytes; ++b)
        pixel |= uint32_t(p[b]) << (8 * (lsb_first ? b : bytes - 1 - b));
      out[x] = cv::Vec3b(Channel(pixel, visual->blue_mask), Channel(pixel, visual->green_mask),
                         Channel(pixel, visual->red_mask));
    }
  }
  return bgr;
}

Status SendX11DeleteWindow(const std::string& display, uint32_t id) {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn, Connection::Open(display));
  xcb_connection_t* c = conn->c();
  xcb_client_message_event_t event{};
  event.response_type = XCB_CLIENT_MESSAGE;
  event.format = 32;
  event.window = id;
  event.type = conn->Atom("WM_PROTOCOLS");
  event.data.data32[0] = conn->Atom("WM_DELETE_WINDOW");
  event.data.data32[1] = XCB_CURRENT_TIME;
  // No event mask: the event goes to the client that created the window.
  xcb_generic_error_t* error =
      xcb_request_check(c, xcb_send_event_checked(c, 0, id, XCB_EVENT_MASK_NO_EVENT,
                                                  reinterpret_cast<const char*>(&event)));
  if (error != nullptr) {
    std::free(error);
    return NotFound("X window " + std::to_string(id) + ": SendEvent failed (gone?)");
  }
  return OkStatus();
}

Status DestroyX11Window(const std::string& display, uint32_t id) {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn, Connection::Open(display));
  xcb_generic_error_t* error =
      xcb_request_check(conn->c(), xcb_destroy_window_checked(conn->c(), id));
  if (error != nullptr) {
    std::free(error);
    return NotFound("X window " + std::to_string(id) + ": DestroyWindow failed (gone?)");
  }
  return OkStatus();
}

}  // namespace cvbar::testing_util
