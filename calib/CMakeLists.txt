# cvbar_canvas_file: the canvas calibration file (cvbar.canvas.v1), OpenCV
# core only, so that cvbar_render reads it without linking the calibration;
# opencv_error.h (one-line OpenCV messages) is shared with cvbar_calib.
cvbar_add_library(cvbar_canvas_file SRCS canvas_file.cc HEADERS canvas_file.h opencv_error.h
  PUBLIC_LINK_LIBS cvbar_base opencv_core)
target_include_directories(cvbar_canvas_file SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# cvbar_calib: every other source and header of the folder, except the
# cvbar-calib command line (calib_cli), which is cvbar_calib_app over it; the
# library sees no calib_cli.h (tests/layers).
file(GLOB CVBAR_CALIB_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER CVBAR_CALIB_SRCS EXCLUDE REGEX "(main|canvas_file|calib_cli)\\.cc$")
file(GLOB CVBAR_CALIB_HEADERS CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
list(FILTER CVBAR_CALIB_HEADERS EXCLUDE REGEX "^(canvas_file|opencv_error|calib_cli)\\.h$")
cvbar_add_library(cvbar_calib SRCS ${CVBAR_CALIB_SRCS} HEADERS ${CVBAR_CALIB_HEADERS}
  PUBLIC_LINK_LIBS cvbar_sources cvbar_canvas_file
  PRIVATE_LINK_LIBS opencv_imgcodecs opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres)
# cvbar_calib_app: cvbar-calib's subcommands, options and exit codes (calib_cli.h).
cvbar_add_library(cvbar_calib_app SRCS calib_cli.cc HEADERS calib_cli.h
  PUBLIC_LINK_LIBS cvbar_calib)
cvbar_add_executable(cvbar-calib SRCS main.cc LINK_LIBS cvbar_calib_app)
