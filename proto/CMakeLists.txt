# Wire protocol: generated protobuf code + the framing codec + the plain-struct
# conversions. Linked only by the network layers (cvbar_net's PoseServer in
# server/net, cvbar_poseclient in client/pose), always PRIVATELY, so no other
# target sees protobuf headers.
#
# cvbar.proto is compiled by protoc at build time into
# ${CMAKE_BINARY_DIR}/proto/cvbar.pb.{h,cc}; include it as "proto/cvbar.pb.h".
set(_cvbar_pb_dir ${CMAKE_BINARY_DIR}/proto)
set(_cvbar_pb_srcs ${_cvbar_pb_dir}/cvbar.pb.cc ${_cvbar_pb_dir}/cvbar.pb.h)
add_custom_command(
  OUTPUT ${_cvbar_pb_srcs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_cvbar_pb_dir}
  COMMAND protobuf::protoc --cpp_out=${CMAKE_BINARY_DIR} -I${CMAKE_SOURCE_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/cvbar.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cvbar.proto protobuf::protoc
  COMMENT "protoc proto/cvbar.proto"
  VERBATIM)
# Generated code is not ours to warn about.
set_source_files_properties(${_cvbar_pb_dir}/cvbar.pb.cc PROPERTIES COMPILE_OPTIONS "-w")

# Boost (Asio, header-only) is the network layers' shared dependency.
cvbar_add_library(cvbar_proto
  SRCS ${_cvbar_pb_srcs} framing.cc convert.cc
  PUBLIC_LINK_LIBS cvbar_base protobuf::libprotobuf Boost::headers)
