# The server side of cvbar.v1: PoseServer (Boost.Asio) and the PoseService
# interface it calls. Its public headers show only plain structs; the wire
# protocol (cvbar_proto, protobuf) stays private. server_core.h and session.h
# are its own (the sessions, the fan-out and the UDP stream share them).
cvbar_add_library(cvbar_net
  SRCS pose_server.cc session.cc session_requests.cc subscription_fanout.cc udp_stream.cc
       subscription.cc udp_sender.cc access.cc send_pool.cc swap_barrier.cc
  PUBLIC_LINK_LIBS cvbar_base PRIVATE_LINK_LIBS cvbar_proto Boost::headers)
