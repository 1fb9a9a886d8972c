# Wire protocol: generated protobuf code + the framing codec + the plain-struct
# conversions. Linked only by the network layers (cvbar_net's PoseServer in
# server/net, cvbar_poseclient in client/pose), always PRIVATELY, so no other
# target sees protobuf headers.
#
# cvbar.proto is compiled by protoc at build time into cvbar_proto's include
# surface, ${CVBAR_INCLUDE_ROOT}/cvbar_proto/proto/cvbar.pb.{h,cc}, beside links
# to framing.h and convert.h; include it as "proto/cvbar.pb.h". Only targets
# that link cvbar_proto see that folder.
set(_cvbar_pb_root ${CVBAR_INCLUDE_ROOT}/cvbar_proto)
set(_cvbar_pb_dir ${_cvbar_pb_root}/proto)
set(_cvbar_pb_srcs ${_cvbar_pb_dir}/cvbar.pb.cc ${_cvbar_pb_dir}/cvbar.pb.h)
add_custom_command(
  OUTPUT ${_cvbar_pb_srcs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_cvbar_pb_dir}
  COMMAND protobuf::protoc --cpp_out=${_cvbar_pb_root} -I${CMAKE_SOURCE_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/cvbar.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cvbar.proto protobuf::protoc
  COMMENT "protoc proto/cvbar.proto"
  VERBATIM)
# Generated code is not ours to warn about.
set_source_files_properties(${_cvbar_pb_dir}/cvbar.pb.cc PROPERTIES COMPILE_OPTIONS "-w")

cvbar_add_library(cvbar_proto
  SRCS ${_cvbar_pb_srcs} framing.cc convert.cc datagram.cc
  HEADERS framing.h convert.h datagram.h
  PUBLIC_LINK_LIBS cvbar_base protobuf::libprotobuf)
