# cvbar_trackd: the daemon, its config and sinks: every source and header of
# the folder except the cvbar-trackd command line (trackd_cli), which is
# cvbar_trackd_app over it; the library sees no trackd_cli.h (tests/layers).
file(GLOB CVBAR_TRACKD_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_TRACKD_SRCS EXCLUDE REGEX "(main|trackd_cli)\\.cc$")
file(GLOB CVBAR_TRACKD_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
list(FILTER CVBAR_TRACKD_HEADERS EXCLUDE REGEX "^trackd_cli\\.h$")
cvbar_add_library(cvbar_trackd
  SRCS ${CVBAR_TRACKD_SRCS}
  HEADERS ${CVBAR_TRACKD_HEADERS}
  PUBLIC_LINK_LIBS cvbar_sources cvbar_net cvbar_console
  PRIVATE_LINK_LIBS yaml-cpp)
# cvbar_trackd_app: cvbar-trackd's options, signals and exit codes (trackd_cli.h).
cvbar_add_library(cvbar_trackd_app SRCS trackd_cli.cc HEADERS trackd_cli.h
  PUBLIC_LINK_LIBS cvbar_trackd)
cvbar_add_executable(cvbar-trackd SRCS main.cc LINK_LIBS cvbar_trackd_app)
