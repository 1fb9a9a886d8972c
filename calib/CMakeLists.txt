file(GLOB CVBAR_CALIB_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_CALIB_SRCS EXCLUDE REGEX "main\\.cc$")
cvbar_add_library(cvbar_calib SRCS ${CVBAR_CALIB_SRCS} PUBLIC_LINK_LIBS cvbar_sources
  PRIVATE_LINK_LIBS opencv_imgcodecs opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres)
cvbar_add_executable(cvbar-calib SRCS main.cc LINK_LIBS cvbar_calib)
