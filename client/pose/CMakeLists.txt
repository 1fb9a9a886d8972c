# PoseClient (Boost.Asio, cvbar.v1 over TCP). The wire protocol stays private:
# users of cvbar_poseclient see only plain structs. The cvbar-pose command
# line is cvbar_pose_app, over it; the library (and so the renderer, which
# links it) sees no pose_cli.h (tests/layers).
# pose_client_impl.h (PoseClient::Impl, shared by the pose_client*.cc files)
# is on a private surface of its own, so users of the library never see it.
add_library(cvbar_poseclient_impl INTERFACE)
cvbar_include_surface(cvbar_poseclient_impl client/pose SCOPE INTERFACE FILES pose_client_impl.h)
cvbar_add_library(cvbar_poseclient
  SRCS pose_client.cc pose_client_transport.cc pose_client_calls.cc pose_client_stream.cc
       clock_sync.cc
  HEADERS pose_client.h clock_sync.h
  PUBLIC_LINK_LIBS cvbar_base
  PRIVATE_LINK_LIBS cvbar_poseclient_impl cvbar_proto Boost::headers)
# cvbar_pose_app: cvbar-pose's options, output formats and exit codes (pose_cli.h).
cvbar_add_library(cvbar_pose_app SRCS pose_cli.cc HEADERS pose_cli.h
  PUBLIC_LINK_LIBS cvbar_poseclient)
cvbar_add_executable(cvbar-pose SRCS cvbar_pose_main.cc LINK_LIBS cvbar_pose_app)

