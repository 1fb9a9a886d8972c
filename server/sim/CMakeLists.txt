# The simulated camera rig: scene, named scenarios, procedural room, ray-cast
# cameras and ground truth. Sources and tests use it; the pipeline never does.
# Every .cc here belongs to the library.
file(GLOB CVBAR_SIM_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
cvbar_add_library(cvbar_sim
  SRCS ${CVBAR_SIM_SRCS}
  PUBLIC_LINK_LIBS cvbar_vision opencv_core
  PRIVATE_LINK_LIBS opencv_imgproc)
