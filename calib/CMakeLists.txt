# cvbar_canvas_file: the canvas calibration file (cvbar.canvas.v1), OpenCV
# core only, so that cvbar_render reads it without linking the calibration.
cvbar_add_library(cvbar_canvas_file SRCS canvas_file.cc HEADERS canvas_file.h
  PUBLIC_LINK_LIBS cvbar_base opencv_core)
target_include_directories(cvbar_canvas_file SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

file(GLOB CVBAR_CALIB_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_CALIB_SRCS EXCLUDE REGEX "(main|canvas_file)\\.cc$")
cvbar_add_library(cvbar_calib SRCS ${CVBAR_CALIB_SRCS} PUBLIC_LINK_LIBS cvbar_sources cvbar_canvas_file
  PRIVATE_LINK_LIBS opencv_imgcodecs opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres)
cvbar_add_executable(cvbar-calib SRCS main.cc LINK_LIBS cvbar_calib)
