# Vision and geometry: cameras, the tracking pipeline's stages, the tracker
# that chains them. No I/O to devices, no network.
# Every .cc here belongs to the library (benchmarks live in tests/).
file(GLOB CVBAR_VISION_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
cvbar_add_library(cvbar_vision
  SRCS ${CVBAR_VISION_SRCS}
  PUBLIC_LINK_LIBS cvbar_base opencv_core
  PRIVATE_LINK_LIBS yaml-cpp)
target_include_directories(cvbar_vision SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
