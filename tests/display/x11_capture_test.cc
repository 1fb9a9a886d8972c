// The test side's X11 reader (x11_capture.h) and cvbar-x11-shot against a
// real Xvfb: a window painted with known colours by core X drawing reads
// back as those colours (the window, and the root window at its place), the
// window list and the title search, the PNGs the tool writes, and the errors
// without a server, without the window and for an unwritable file.
#include "tests/display/x11_capture.h"

#include <gtest/gtest.h>
#include <xcb/xcb.h>

#include <cstdlib>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "tests/display/xvfb_fixture.h"

namespace cvbar::testing_util {
namespace {

// A window of this test's own client at (x, y), w x h: its left half filled
// with pure red, its right half with (r, g, b) = (0x12, 0x34, 0x56). Xvfb's
// TrueColor visual keeps red at 0xff0000, green at 0xff00, blue at 0xff.
// The window lives as long as the object (the connection).
class PaintedWindow {
 public:
  PaintedWindow(const std::string& display, int x, int y, int w, int h, const std::string& title)
      : c_(xcb_connect(display.c_str(), nullptr)) {
    if (xcb_connection_has_error(c_) != 0) return;
    xcb_screen_t* screen = xcb_setup_roots_iterator(xcb_get_setup(c_)).data;
    id_ = xcb_generate_id(c_);
    const uint32_t back = screen->black_pixel;
    xcb_create_window(c_, XCB_COPY_FROM_PARENT, id_, screen->root, int16_t(x), int16_t(y),
                      uint16_t(w), uint16_t(h), 0, XCB_WINDOW_CLASS_INPUT_OUTPUT,
                      screen->root_visual, XCB_CW_BACK_PIXEL, &back);
    xcb_change_property(c_, XCB_PROP_MODE_REPLACE, id_, XCB_ATOM_WM_NAME, XCB_ATOM_STRING, 8,
                        uint32_t(title.size()), title.data());
    xcb_map_window(c_, id_);
    // No window manager: mapped once the server has the request.
    std::free(xcb_get_input_focus_reply(c_, xcb_get_input_focus(c_), nullptr));
    Fill(0, 0, w / 2, h, 0xff0000);
    Fill(w / 2, 0, w - w / 2, h, 0x123456);
    std::free(xcb_get_input_focus_reply(c_, xcb_get_input_focus(c_), nullptr));
  }
  ~PaintedWindow() { xcb_disconnect(c_); }
  bool ok() const { return id_ != 0; }
  uint32_t id() const { return id_; }

 private:
  void Fill(int x, int y, int w, int h, uint32_t pixel) {
    const xcb_gcontext_t gc = xcb_generate_id(c_);
    xcb_create_gc(c_, gc, id_, XCB_GC_FOREGROUND, &pixel);
    const xcb_rectangle_t r{int16_t(x), int16_t(y), uint16_t(w), uint16_t(h)};
    xcb_poly_fill_rectangle(c_, id_, gc, 1, &r);
    xcb_free_gc(c_, gc);
  }

  xcb_connection_t* c_;
  uint32_t id_ = 0;
};

// The painted pattern at (x0, y0) of `bgr`, w x h: every pixel.
void ExpectPattern(const cv::Mat& bgr, int x0, int y0, int w, int h) {
  ASSERT_EQ(bgr.type(), CV_8UC3);
  int wrong = 0;
  for (int y = y0; y < y0 + h; ++y) {
    for (int x = x0; x < x0 + w; ++x) {
      const cv::Vec3b want = x - x0 < w / 2 ? cv::Vec3b(0, 0, 255) : cv::Vec3b(0x56, 0x34, 0x12);
      if (bgr.at<cv::Vec3b>(y, x) != want && ++wrong <= 3)
        ADD_FAILURE() << "pixel " << x << "," << y << ": " << bgr.at<cv::Vec3b>(y, x) << ", want "
                      << want;
    }
  }
  EXPECT_EQ(wrong, 0);
}

TEST(X11Capture, AWindowReadsBackAsTheColoursItWasPaintedWith) {
  Xvfb x({.width = 320, .height = 240});
  ASSERT_TRUE(x.ok()) << x.error();
  PaintedWindow painted(x.display(), 40, 30, 64, 32, "cvbar painted");
  ASSERT_TRUE(painted.ok());
  Result<cv::Mat> window = CaptureX11Window(x.display(), painted.id());
  ASSERT_TRUE(window.ok()) << window.status().ToString();
  ASSERT_EQ(window->cols, 64);
  ASSERT_EQ(window->rows, 32);
  ExpectPattern(*window, 0, 0, 64, 32);
  // The whole screen: the pattern at the window's place, black elsewhere.
  Result<cv::Mat> root = CaptureX11Window(x.display(), 0);
  ASSERT_TRUE(root.ok()) << root.status().ToString();
  ASSERT_EQ(root->cols, 320);
  ASSERT_EQ(root->rows, 240);
  ExpectPattern(*root, 40, 30, 64, 32);
  EXPECT_EQ(cv::countNonZero((*root)(cv::Rect(0, 0, 40, 240)).reshape(1)), 0);
  EXPECT_EQ(cv::countNonZero((*root)(cv::Rect(104, 0, 216, 240)).reshape(1)), 0);
}

TEST(X11Capture, ListsAndFindsTheWindowsByTitle) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  PaintedWindow a(x.display(), 5, 6, 20, 10, "cvbar first");
  PaintedWindow b(x.display(), 50, 60, 30, 40, "cvbar second");
  Result<std::vector<X11TopWindow>> all = ListX11Windows(x.display());
  ASSERT_TRUE(all.ok()) << all.status().ToString();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, a.id());  // bottom to top
  EXPECT_EQ((*all)[1].title, "cvbar second");
  Result<X11TopWindow> found = FindX11Window(x.display(), "second");
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  EXPECT_EQ(found->id, b.id());
  EXPECT_TRUE(found->mapped);
  EXPECT_EQ(found->x, 50);
  EXPECT_EQ(found->y, 60);
  EXPECT_EQ(found->width, 30);
  EXPECT_EQ(found->height, 40);
  Result<X11TopWindow> missing = FindX11Window(x.display(), "third");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message(),
            "no mapped X window titled '*third*' (mapped: 'cvbar first', 'cvbar second')");
  // A window that is gone cannot be captured, sent to or destroyed.
  EXPECT_EQ(CaptureX11Window(x.display(), 0x7fffff).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(SendX11DeleteWindow(x.display(), 0x7fffff).code(), StatusCode::kNotFound);
  EXPECT_EQ(DestroyX11Window(x.display(), 0x7fffff).code(), StatusCode::kNotFound);
}

TEST(X11Capture, WithoutAServerEveryCallSaysWhichDisplay) {
  if (std::filesystem::exists("/tmp/.X11-unix/X9")) GTEST_FAIL() << ":9 is served here";
  EXPECT_EQ(ListX11Windows(":9").status().message(), "cannot open X display ':9'");
  EXPECT_EQ(FindX11Window(":9", "x").status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(CaptureX11Window(":9", 0).status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(SendX11DeleteWindow(":9", 1).code(), StatusCode::kUnavailable);
}

// Absolute: one run changes into its own folder.
std::string Shot() { return std::filesystem::absolute(BinDir()).string() + "/cvbar-x11-shot"; }

TEST(X11Shot, SavesTheWindowOrTheScreenAsPng) {
  Xvfb x({.width = 200, .height = 100});
  ASSERT_TRUE(x.ok()) << x.error();
  PaintedWindow painted(x.display(), 10, 20, 48, 24, "cvbar-render output 0 (left eye)");
  ASSERT_TRUE(painted.ok());
  TempDir dir;
  const std::string window_png = dir.File("w.png"), root_png = dir.File("root.png");
  CommandResult r =
      RunCommand(Shot() + " --display " + x.display() + " --title 'output 0' --out " + window_png);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out, "");
  const cv::Mat w = cv::imread(window_png, cv::IMREAD_COLOR);
  ASSERT_EQ(w.cols, 48);
  ASSERT_EQ(w.rows, 24);
  ExpectPattern(w, 0, 0, 48, 24);
  // $DISPLAY (the fixture's) and the root window by default.
  r = RunCommand("cd " + dir.path() + " && " + Shot());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const cv::Mat root = cv::imread(dir.File("shot.png"), cv::IMREAD_COLOR);
  ASSERT_EQ(root.cols, 200);
  ASSERT_EQ(root.rows, 100);
  ExpectPattern(root, 10, 20, 48, 24);
  // --list: one line per top-level window.
  r = RunCommand(Shot() + " --list");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find(" 48x24+10+20 mapped 'cvbar-render output 0 (left eye)'\n"),
            std::string::npos)
      << r.out;
}

TEST(X11Shot, FailuresAreOneLine) {
  Xvfb x;
  ASSERT_TRUE(x.ok()) << x.error();
  TempDir dir;
  CommandResult r = RunCommand(Shot() + " --title nothing --wait 0.2 --out " + dir.File("a.png"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-x11-shot: no mapped X window titled '*nothing*' (mapped: none)\n");
  r = RunCommand(Shot() + " --out " + dir.File("no/dir/a.png"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-x11-shot: " + dir.File("no/dir/a.png") + ": cannot write the PNG\n");
  EXPECT_TRUE(std::filesystem::is_empty(dir.path())) << "a temporary file was left";
  r = RunCommand(Shot() + " --display :9");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "cvbar-x11-shot: cannot open X display ':9'\n");
  r = RunCommand(Shot() + " --wait -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-x11-shot: --wait: must be in [0, 3600] s (see --help)\n");
}

}  // namespace
}  // namespace cvbar::testing_util
