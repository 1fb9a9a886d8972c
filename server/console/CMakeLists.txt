# cvbar_console: the operator console, served by the daemon (HTTP and
# WebSocket on Boost.Beast, README.md): every source and header of the
# folder. It sees the pose service's interface and the tracker, never the
# daemon (server/trackd links it through one sink); the V4L2 devices
# (controls, previews) through cvbar_sources.
file(GLOB CVBAR_CONSOLE_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
file(GLOB CVBAR_CONSOLE_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
if(CVBAR_CONSOLE_SRCS)
  cvbar_add_library(cvbar_console
    SRCS ${CVBAR_CONSOLE_SRCS}
    HEADERS ${CVBAR_CONSOLE_HEADERS}
    PUBLIC_LINK_LIBS cvbar_net cvbar_vision cvbar_calib
    PRIVATE_LINK_LIBS cvbar_sources Boost::headers opencv_imgcodecs opencv_imgproc)
endif()

# The pages, and the JavaScript libraries they use (from npm, at build time).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/web/CMakeLists.txt)
  add_subdirectory(web)
endif()
