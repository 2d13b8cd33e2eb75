# The Python client: its stubs are generated here from proto/ by protoc and Debian's
# grpc_python_plugin, beside a copy of the package, so PYTHONPATH=<build>/python runs it.
# grpc.health.v1 and reflection are generated into the package (lprnet_client/health.proto):
# a top-level grpc/health/ of ours would be shadowed by the grpc package itself.
find_program(LPRNET_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(py ${CMAKE_BINARY_DIR}/python)
set(py_proto ${CMAKE_CURRENT_BINARY_DIR}/proto)
set(proto_root ${CMAKE_SOURCE_DIR}/proto)
configure_file(${LPRNET_GRPC_PROTO_DIR}/grpc/health/v1/health.proto
               ${py_proto}/lprnet_client/health.proto COPYONLY)
# Reflection (v1alpha, what grpc 1.51's server offers), for tools that browse the service.
configure_file(${LPRNET_GRPC_PROTO_DIR}/grpc/reflection/v1alpha/reflection.proto
               ${py_proto}/lprnet_client/reflection.proto COPYONLY)

set(outs ${py}/lprnet/v1/points_pb2.py ${py}/lprnet/v1/service_pb2.py
         ${py}/lprnet/v1/service_pb2_grpc.py ${py}/lprnet_client/health_pb2.py
         ${py}/lprnet_client/health_pb2_grpc.py ${py}/lprnet_client/reflection_pb2.py
         ${py}/lprnet_client/reflection_pb2_grpc.py)
add_custom_command(
  OUTPUT ${outs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${py}
  COMMAND protobuf::protoc -I${proto_root} --python_out=${py} --grpc_out=${py}
          --plugin=protoc-gen-grpc=${LPRNET_GRPC_PYTHON_PLUGIN}
          ${proto_root}/lprnet/v1/points.proto ${proto_root}/lprnet/v1/service.proto
  COMMAND protobuf::protoc -I${py_proto} --python_out=${py} --grpc_out=${py}
          --plugin=protoc-gen-grpc=${LPRNET_GRPC_PYTHON_PLUGIN}
          ${py_proto}/lprnet_client/health.proto ${py_proto}/lprnet_client/reflection.proto
  DEPENDS ${proto_root}/lprnet/v1/points.proto ${proto_root}/lprnet/v1/service.proto
          ${py_proto}/lprnet_client/health.proto ${py_proto}/lprnet_client/reflection.proto
  COMMENT "Python stubs" VERBATIM)

set(copied)
foreach(f __init__.py client.py las.py)
  add_custom_command(OUTPUT ${py}/lprnet_client/${f}
                     COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/lprnet_client/${f}
                             ${py}/lprnet_client/${f}
                     DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lprnet_client/${f} VERBATIM)
  list(APPEND copied ${py}/lprnet_client/${f})
endforeach()
add_custom_target(lprnet_python_client ALL DEPENDS ${outs} ${copied})
