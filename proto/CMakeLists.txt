# Generated code of the wire contract, one library both server and client link (as in grpc's
# route_guide example). grpc.health.v1 comes from Debian's grpc-proto package. The commands are
# spelled out because protobuf_generate (CMake 3.25) misplaces outputs of protos that live
# outside the source tree.
set(LPRNET_GRPC_PROTO_DIR /usr/share/grpc-proto CACHE PATH "Root of grpc's own .proto files")
set(LPRNET_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${LPRNET_PROTO_OUT})

set(LPRNET_PROTO_SOURCES)
# lprnet_protoc(<import root> <path under it>): C++ and gRPC stubs for one .proto file.
function(lprnet_protoc root rel)
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  set(outs ${LPRNET_PROTO_OUT}/${stem}.pb.cc ${LPRNET_PROTO_OUT}/${stem}.pb.h
           ${LPRNET_PROTO_OUT}/${stem}.grpc.pb.cc ${LPRNET_PROTO_OUT}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc -I${root} --cpp_out=${LPRNET_PROTO_OUT} --grpc_out=${LPRNET_PROTO_OUT}
            --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin> ${root}/${rel}
    DEPENDS ${root}/${rel} gRPC::grpc_cpp_plugin
    COMMENT "protoc ${rel}" VERBATIM)
  set(LPRNET_PROTO_SOURCES ${LPRNET_PROTO_SOURCES} ${outs} PARENT_SCOPE)
endfunction()

lprnet_protoc(${CMAKE_CURRENT_SOURCE_DIR} lprnet/v1/points.proto)
lprnet_protoc(${CMAKE_CURRENT_SOURCE_DIR} lprnet/v1/service.proto)
lprnet_protoc(${LPRNET_GRPC_PROTO_DIR} grpc/health/v1/health.proto)

add_library(lprnet_proto ${LPRNET_PROTO_SOURCES})
add_library(lprnet::proto ALIAS lprnet_proto)
target_link_libraries(lprnet_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(lprnet_proto PUBLIC $<BUILD_INTERFACE:${LPRNET_PROTO_OUT}>)

# Chunk encoding and assembly shared by server and client (links the core's cloud and CRS code,
# never the model).
add_library(lprnet_wire wire.cc)
add_library(lprnet::wire ALIAS lprnet_wire)
target_include_directories(lprnet_wire PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_wire PUBLIC lprnet_proto lprnet::cloud PRIVATE lprnet::io)
lprnet_set_warnings(lprnet_wire)
