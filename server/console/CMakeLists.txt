# The operator console, served by the daemon (README.md).
#
# cvbar_console_http is the HTTP/WebSocket server alone (http_server.h:
# Beast, access, limits, static files) and the JSON reader of requests, with
# only cvbar_net (its tokens) below it, so the fuzz build (CVBAR_FUZZ) can
# take it: fuzz_console_request. http_internal.h stays off every surface.
set(CVBAR_CONSOLE_HTTP_SRCS http_server.cc http_session.cc http_request.cc http_answer.cc
                            ws_session.cc static_files.cc json_reader.cc)
add_library(cvbar_console_http_impl INTERFACE)
cvbar_include_surface(cvbar_console_http_impl server/console SCOPE INTERFACE FILES http_internal.h)
cvbar_add_library(cvbar_console_http
  SRCS ${CVBAR_CONSOLE_HTTP_SRCS}
  HEADERS http_server.h static_files.h json_reader.h
  PUBLIC_LINK_LIBS cvbar_net
  PRIVATE_LINK_LIBS cvbar_console_http_impl Boost::headers Threads::Threads)
if(CVBAR_FUZZ)
  return()
endif()

# cvbar_console: every other source and header of the folder. It sees the
# pose service's interface, the tracker and the calibration, never the daemon
# (server/trackd links it through one sink).
file(GLOB CVBAR_CONSOLE_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(TRANSFORM CVBAR_CONSOLE_HTTP_SRCS PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
list(REMOVE_ITEM CVBAR_CONSOLE_SRCS ${CVBAR_CONSOLE_HTTP_SRCS})
file(GLOB CVBAR_CONSOLE_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
list(REMOVE_ITEM CVBAR_CONSOLE_HEADERS http_server.h static_files.h json_reader.h http_internal.h)
cvbar_add_library(cvbar_console
  SRCS ${CVBAR_CONSOLE_SRCS}
  HEADERS ${CVBAR_CONSOLE_HEADERS}
  PUBLIC_LINK_LIBS cvbar_console_http cvbar_net cvbar_vision cvbar_calib
  PRIVATE_LINK_LIBS cvbar_sources Boost::headers opencv_imgcodecs opencv_imgproc)

# The pages, and the JavaScript libraries they use (from npm, at build time).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/web/CMakeLists.txt)
  add_subdirectory(web)
endif()
