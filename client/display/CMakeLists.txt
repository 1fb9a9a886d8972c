# cvbar_display: windows and displays a swapchain presents to -- X11 (xcb,
# RandR for named outputs, the Present extension for completion times),
# Wayland, and VK_KHR_display without a window system -- and the swapchain
# itself. Knows nothing of volumes or stages; the renderer writes into the
# swapchain images it hands out.

# Wayland: libwayland-client (libwayland-dev) and the client code of the
# protocols beyond the core one, generated here by wayland-scanner from the
# XML of wayland-protocols: xdg-shell (toplevel windows) and xdg-output
# (output names on compositors whose wl_output is older than version 4, such
# as Debian 12's weston 10). The generated code is C, hence the C language.
enable_language(C)
pkg_check_modules(WAYLAND_CLIENT REQUIRED IMPORTED_TARGET wayland-client)
pkg_check_modules(WAYLAND_PROTOCOLS REQUIRED wayland-protocols)
pkg_get_variable(WAYLAND_PROTOCOLS_DIR wayland-protocols pkgdatadir)
find_program(WAYLAND_SCANNER wayland-scanner REQUIRED)
set(wayland_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/wayland_protocols)
file(MAKE_DIRECTORY ${wayland_gen_dir})
set(wayland_gen_srcs "")
# <name>-client-protocol.h and <name>-protocol.c from ${WAYLAND_PROTOCOLS_DIR}/<xml>.
foreach(xml stable/xdg-shell/xdg-shell.xml unstable/xdg-output/xdg-output-unstable-v1.xml)
  get_filename_component(name ${xml} NAME_WE)
  set(header ${wayland_gen_dir}/${name}-client-protocol.h)
  set(code ${wayland_gen_dir}/${name}-protocol.c)
  add_custom_command(
    OUTPUT ${header} ${code}
    COMMAND ${WAYLAND_SCANNER} client-header ${WAYLAND_PROTOCOLS_DIR}/${xml} ${header}
    COMMAND ${WAYLAND_SCANNER} private-code ${WAYLAND_PROTOCOLS_DIR}/${xml} ${code}
    DEPENDS ${WAYLAND_PROTOCOLS_DIR}/${xml}
    COMMENT "wayland-scanner ${name}"
    VERBATIM)
  list(APPEND wayland_gen_srcs ${header} ${code})
endforeach()

pkg_check_modules(XCB REQUIRED IMPORTED_TARGET xcb xcb-randr xcb-present)
# Xlib only for VK_EXT_acquire_xlib_display (direct mode taking an X output).
pkg_check_modules(X11 REQUIRED IMPORTED_TARGET x11)
cvbar_add_library(cvbar_display
  SRCS display_window.cc x11_window.cc direct_display.cc open_window.cc swapchain.cc
       wayland_connection.cc wayland_window.cc ${wayland_gen_srcs}
  PUBLIC_LINK_LIBS cvbar_base cvbar_gpu
  PRIVATE_LINK_LIBS PkgConfig::XCB PkgConfig::X11 PkgConfig::WAYLAND_CLIENT)
# The generated headers are the library's own, never part of its surface.
target_include_directories(cvbar_display SYSTEM PRIVATE ${wayland_gen_dir})

