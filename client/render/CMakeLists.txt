# cvbar_render: headless Vulkan stereo DVR: volume sources (whole texture,
# paged brick store), the stages (ray marcher, slices, overlay, projector
# warp), the renderer that runs them per eye, output sinks, screen config,
# pose input and the frame lock (frame_lock.cc: schedule and swap barrier, no
# Vulkan) (layer: gpu + volume + view + brick + pose client + canvas file
# → render; never cvbar_calib). Every source and header of the folder except
# the cvbar-render command line (render_app*), which is cvbar_render_app over
# it; the library sees no render_app.h (tests/layers).
file(GLOB CVBAR_RENDER_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_RENDER_SRCS EXCLUDE REGEX "(main|/render_app(_[a-z]+)?)\\.cc$")
file(GLOB CVBAR_RENDER_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
list(FILTER CVBAR_RENDER_HEADERS EXCLUDE REGEX "^render_app(_[a-z]+)?\\.h$")
cvbar_add_library(cvbar_render
  SRCS ${CVBAR_RENDER_SRCS}
  HEADERS ${CVBAR_RENDER_HEADERS}
  PUBLIC_LINK_LIBS cvbar_base cvbar_gpu cvbar_display cvbar_view cvbar_volume cvbar_brick cvbar_poseclient
                   cvbar_canvas_file
  PRIVATE_LINK_LIBS yaml-cpp)
# OpenCV only for PNG encoding (core + imgcodecs), kept private.
target_include_directories(cvbar_render SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(cvbar_render PRIVATE opencv_core opencv_imgcodecs)
add_dependencies(cvbar_render cvbar_shaders)
# cvbar_render_app: cvbar-render's options, signals and exit codes
# (render_app.h) and the run composed from them (render_app_compose.h; the
# frame loop and the exit lines are the library's); the client tests call
# its ParseRenderAppArgs/RunRenderApp.
cvbar_add_library(cvbar_render_app SRCS render_app.cc render_app_compose.cc render_app_displays.cc
  HEADERS render_app.h render_app_compose.h
  PUBLIC_LINK_LIBS cvbar_render cvbar_display)
cvbar_add_executable(cvbar-render SRCS main.cc LINK_LIBS cvbar_render_app)
