# cvbar_brick: the brick store (format, reader, streaming writer) and the
# cvbar-brick preprocessor (layer: cvbar_base + cvbar_volume → cvbar_brick;
# no Vulkan: the renderer's runtime cache links it, never the reverse).
cvbar_add_library(cvbar_brick
  SRCS brick_store.cc brick_writer.cc brick_app.cc brick_cache.cc
  PUBLIC_LINK_LIBS cvbar_base cvbar_volume Threads::Threads
  PRIVATE_LINK_LIBS ZLIB::ZLIB PkgConfig::LZ4 PkgConfig::ZSTD opencv_core opencv_imgcodecs)
target_include_directories(cvbar_brick SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
cvbar_add_executable(cvbar-brick SRCS main.cc LINK_LIBS cvbar_brick)
