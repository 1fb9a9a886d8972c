# Wire protocol: generated protobuf code + the framing codec. Linked only by
# the network layers (server/trackd's publisher, client/pose).
cvbar_add_library(cvbar_proto SRCS framing.cc PUBLIC_LINK_LIBS cvbar_base protobuf::libprotobuf)
