# cvbar_volume: the volume readers (NIfTI, raw) alone, without Vulkan, so the
# brick preprocessor (client/brick) reads volumes without the renderer.
cvbar_add_library(cvbar_volume SRCS volume.cc HEADERS volume.h
  PUBLIC_LINK_LIBS cvbar_base
  PRIVATE_LINK_LIBS ZLIB::ZLIB)
# cvbar_render: headless Vulkan stereo DVR (layer: cvbar_base + cvbar_poseclient +
# cvbar_canvas_file → cvbar_render; never cvbar_calib): every source and header
# of the folder except the cvbar-render command line (render_app), which is
# cvbar_render_app over it; the library sees no render_app.h (tests/layers).
file(GLOB CVBAR_RENDER_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_RENDER_SRCS EXCLUDE REGEX "(main|/volume|/render_app)\\.cc$")
file(GLOB CVBAR_RENDER_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
list(FILTER CVBAR_RENDER_HEADERS EXCLUDE REGEX "^render_app\\.h$")
cvbar_add_library(cvbar_render
  SRCS ${CVBAR_RENDER_SRCS}
  HEADERS ${CVBAR_RENDER_HEADERS}
  PUBLIC_LINK_LIBS cvbar_base cvbar_volume cvbar_brick cvbar_poseclient cvbar_canvas_file Vulkan::Vulkan
  PRIVATE_LINK_LIBS ZLIB::ZLIB yaml-cpp)
# OpenCV only for PNG encoding (core + imgcodecs), kept private.
target_include_directories(cvbar_render SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(cvbar_render PRIVATE opencv_core opencv_imgcodecs)
add_dependencies(cvbar_render cvbar_shaders)
# cvbar_render_app: cvbar-render's options, render loop, signals and exit
# codes (render_app.h); the client tests call its ParseRenderAppArgs/RunRenderApp.
cvbar_add_library(cvbar_render_app SRCS render_app.cc HEADERS render_app.h
  PUBLIC_LINK_LIBS cvbar_render)
cvbar_add_executable(cvbar-render SRCS main.cc LINK_LIBS cvbar_render_app)
