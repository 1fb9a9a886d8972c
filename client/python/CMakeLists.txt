# The Python client (client/python/cvbar): hand-written, on the protobuf
# module protoc generates from proto/cvbar.proto into the build tree,
# build/python/cvbar_proto/cvbar_pb2.py (never committed). Needs only
# Debian's python3-protobuf at run time.
set(_cvbar_py_out ${CMAKE_BINARY_DIR}/python/cvbar_proto)
add_custom_command(
  OUTPUT ${_cvbar_py_out}/cvbar_pb2.py ${_cvbar_py_out}/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_cvbar_py_out}
  COMMAND protobuf::protoc --python_out=${_cvbar_py_out} -I${CMAKE_SOURCE_DIR}/proto
          ${CMAKE_SOURCE_DIR}/proto/cvbar.proto
  COMMAND ${CMAKE_COMMAND} -E touch ${_cvbar_py_out}/__init__.py
  DEPENDS ${CMAKE_SOURCE_DIR}/proto/cvbar.proto protobuf::protoc
  COMMENT "protoc --python_out proto/cvbar.proto"
  VERBATIM)
add_custom_target(cvbar_python ALL DEPENDS ${_cvbar_py_out}/cvbar_pb2.py)
