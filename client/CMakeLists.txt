add_library(lprnet_client client.cc)
add_library(lprnet::client ALIAS lprnet_client)
target_include_directories(lprnet_client PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_client PUBLIC lprnet::proto lprnet::cloud Eigen3::Eigen
                                    PRIVATE lprnet::wire)
lprnet_set_warnings(lprnet_client)

# Piecewise registration fanned out over replicas: the plan and the combination are core's.
add_library(lprnet_client_fanout fanout.cc)
add_library(lprnet::client_fanout ALIAS lprnet_client_fanout)
target_link_libraries(lprnet_client_fanout PUBLIC lprnet::client lprnet::pipeline PRIVATE gRPC::grpc++)
lprnet_set_warnings(lprnet_client_fanout)

add_executable(lprnet-client main.cc)
target_link_libraries(lprnet-client PRIVATE lprnet::client lprnet::client_fanout lprnet::io
                                            lprnet::preprocess CLI11::CLI11
                                            nlohmann_json::nlohmann_json)
lprnet_set_warnings(lprnet-client)
add_dependencies(lprnet-client lprnet_modules_built)
add_subdirectory(python)
