# Frame sources: synthetic rig, image sequences / video files, V4L2 cameras,
# recordings. Each produces synchronised FrameSets for the tracker.
file(GLOB CVBAR_SOURCES_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
cvbar_add_library(cvbar_sources
  SRCS ${CVBAR_SOURCES_SRCS}
  PUBLIC_LINK_LIBS cvbar_vision cvbar_sim opencv_videoio Threads::Threads
  PRIVATE_LINK_LIBS opencv_imgcodecs opencv_imgproc PkgConfig::LIBV4L2 PkgConfig::ZSTD
                    PkgConfig::LZ4 ZLIB::ZLIB)
