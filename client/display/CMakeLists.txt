# cvbar_display: windows and displays a swapchain presents to -- X11 (xcb,
# RandR for named outputs, the Present extension for completion times),
# Wayland, and VK_KHR_display without a window system -- and the swapchain
# itself. Knows nothing of volumes or stages; the renderer writes into the
# swapchain images it hands out.
pkg_check_modules(XCB REQUIRED IMPORTED_TARGET xcb xcb-randr xcb-present)
# Xlib only for VK_EXT_acquire_xlib_display (direct mode taking an X output).
pkg_check_modules(X11 REQUIRED IMPORTED_TARGET x11)
cvbar_add_library(cvbar_display
  SRCS display_window.cc x11_window.cc direct_display.cc open_window.cc swapchain.cc
  PUBLIC_LINK_LIBS cvbar_base cvbar_gpu
  PRIVATE_LINK_LIBS PkgConfig::XCB PkgConfig::X11)
