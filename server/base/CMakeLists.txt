cvbar_add_library(cvbar_base
  SRCS status.cc log.cc file_util.cc json.cc pose_json.cc cli.cc
  PUBLIC_LINK_LIBS Eigen3::Eigen Threads::Threads
  PRIVATE_LINK_LIBS Boost::program_options)
