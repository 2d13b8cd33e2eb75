# The service as a library (main.cc and the tests start it the same way) and the binary.
add_library(lprnet_service server.cc service_common.cc registration_service.cc
                           training_service.cc models_service.cc model_registry.cc jobs.cc
                           convert.cc auth.cc metrics.cc)
target_include_directories(lprnet_service PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(lprnet_service
  PUBLIC lprnet::proto lprnet::wire
  PRIVATE lprnet::core lprnet::learned gRPC::grpc++_reflection spdlog::spdlog nlohmann_json::nlohmann_json
          prometheus-cpp::core)
lprnet_set_warnings(lprnet_service)

add_executable(lprnet-server main.cc)
target_link_libraries(lprnet-server PRIVATE lprnet_service spdlog::spdlog CLI11::CLI11)
target_compile_definitions(lprnet-server PRIVATE LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}")
lprnet_set_warnings(lprnet-server)
add_dependencies(lprnet-server lprnet_modules_built)
