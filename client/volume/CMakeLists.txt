# cvbar_volume: volumes in memory and on disk (NIfTI, raw), transfer
# functions, placement in the world and the empty-space grid. No Vulkan: the
# brick preprocessor and scheduler (client/brick) read and plan with it.
cvbar_add_library(cvbar_volume
  SRCS volume.cc transfer_function.cc volume_placement.cc occupancy_grid.cc
  PUBLIC_LINK_LIBS cvbar_base
  PRIVATE_LINK_LIBS ZLIB::ZLIB)
