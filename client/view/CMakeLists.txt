# cvbar_view: the head-tracked off-axis stereo geometry (frusta from an eye
# and a canvas rectangle, per-eye viewports of a stereo frame, the late pose
# correction's canvas similarity, repeatable head paths). Plain Eigen: the
# brick scheduler culls with it and the renderer draws with it.
cvbar_add_library(cvbar_view
  SRCS frustum.cc viewport.cc late_correction.cc head_path.cc
  PUBLIC_LINK_LIBS cvbar_base)
