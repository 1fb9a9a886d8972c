file(GLOB CVBAR_TRACKD_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_TRACKD_SRCS EXCLUDE REGEX "main\\.cc$")
cvbar_add_library(cvbar_trackd
  SRCS ${CVBAR_TRACKD_SRCS}
  PUBLIC_LINK_LIBS cvbar_sources cvbar_net
  PRIVATE_LINK_LIBS yaml-cpp)
cvbar_add_executable(cvbar-trackd SRCS main.cc LINK_LIBS cvbar_trackd)
