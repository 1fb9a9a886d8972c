# PoseClient (Boost.Asio, cvbar.v1 over TCP). The wire protocol stays private:
# users of cvbar_poseclient see only plain structs. The cvbar-pose command
# line is cvbar_pose_app, over it; the library (and so the renderer, which
# links it) sees no pose_cli.h (tests/layers).
cvbar_add_library(cvbar_poseclient SRCS pose_client.cc clock_sync.cc
  HEADERS pose_client.h clock_sync.h
  PUBLIC_LINK_LIBS cvbar_base PRIVATE_LINK_LIBS cvbar_proto Boost::headers)
# cvbar_pose_app: cvbar-pose's options, output formats and exit codes (pose_cli.h).
cvbar_add_library(cvbar_pose_app SRCS pose_cli.cc HEADERS pose_cli.h
  PUBLIC_LINK_LIBS cvbar_poseclient)
cvbar_add_executable(cvbar-pose SRCS cvbar_pose_main.cc LINK_LIBS cvbar_pose_app)

