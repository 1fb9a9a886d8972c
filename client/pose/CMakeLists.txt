# PoseClient (Boost.Asio, cvbar.v1 over TCP) and the cvbar-pose CLI. The wire
# protocol stays private: users of cvbar_poseclient see only plain structs.
cvbar_add_library(cvbar_poseclient SRCS pose_client.cc pose_cli.cc clock_sync.cc
  PUBLIC_LINK_LIBS cvbar_base PRIVATE_LINK_LIBS cvbar_proto Boost::headers)
cvbar_add_executable(cvbar-pose SRCS cvbar_pose_main.cc LINK_LIBS cvbar_poseclient)

