# cvbar_volume: volumes in memory and on disk (NIfTI, raw, DICOM), transfer
# functions, placement in the world and the empty-space grid. No Vulkan: the
# brick preprocessor and scheduler (client/brick) read and plan with it.
#
# volume_file.h (the gzip stream and size checks shared by the NIfTI and raw
# readers) is on a private surface of its own, so users never see it.
add_library(cvbar_volume_file INTERFACE)
cvbar_include_surface(cvbar_volume_file client/volume SCOPE INTERFACE FILES volume_file.h
                      dicom_series.h)
cvbar_add_library(cvbar_volume
  SRCS volume.cc nifti_reader.cc nrrd_header.cc nrrd_reader.cc raw_reader.cc dicom_reader.cc
       dicom_series.cc volume_file.cc transfer_function.cc volume_placement.cc occupancy_grid.cc
  HEADERS volume.h nrrd.h dicom_reader.h transfer_function.h volume_placement.h occupancy_grid.h
  PUBLIC_LINK_LIBS cvbar_base
  PRIVATE_LINK_LIBS cvbar_volume_file ZLIB::ZLIB gdcmMSFF)
