# Frame sources: synthetic rig, image sequences / video files, V4L2 cameras,
# recordings. Each produces synchronised FrameSets for the tracker.
# Every .cc here belongs to the library. recording.h is implemented by
# recording_format.cc (the bytes: constants, CRC, "Up" filter; its header
# recording_format.h is for the recording_*.cc files only), recording_writer.cc,
# recording_reader.cc, recording_source.cc (replay) and recording_tap.cc;
# v4l2_source.h by v4l2_format.cc (fourccs, ChooseFormat), v4l2_convert.cc
# (YUYV/MJPEG to BGR), v4l2_camera.cc (one device: negotiation, controls,
# mmap buffer ring, Read) and v4l2_source.cc (capture threads, pairing).
file(GLOB CVBAR_SOURCES_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
cvbar_add_library(cvbar_sources
  SRCS ${CVBAR_SOURCES_SRCS}
  PUBLIC_LINK_LIBS cvbar_vision cvbar_sim opencv_videoio Threads::Threads
  PRIVATE_LINK_LIBS opencv_imgcodecs opencv_imgproc PkgConfig::LIBV4L2 PkgConfig::ZSTD
                    PkgConfig::LZ4 ZLIB::ZLIB)
