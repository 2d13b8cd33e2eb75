add_executable(lprnet_io_bench io_bench.cc)
target_link_libraries(lprnet_io_bench PRIVATE lprnet::core benchmark::benchmark)
lprnet_set_warnings(lprnet_io_bench)

add_executable(lprnet_csf_bench csf_bench.cc)
target_link_libraries(lprnet_csf_bench PRIVATE lprnet::core)
lprnet_set_warnings(lprnet_csf_bench)

add_executable(lprnet_model_bench model_bench.cc)
target_link_libraries(lprnet_model_bench PRIVATE lprnet::core benchmark::benchmark ${TORCH_LIBRARIES})
target_include_directories(lprnet_model_bench PRIVATE ${CMAKE_SOURCE_DIR}/core/src/model)
lprnet_set_warnings(lprnet_model_bench)

add_executable(lprnet_register_bench register_bench.cc)
target_link_libraries(lprnet_register_bench PRIVATE lprnet::core)
lprnet_set_warnings(lprnet_register_bench)

if(LPRNET_BUILD_SERVICE)
  add_executable(lprnet_service_bench service_bench.cc)
  target_link_libraries(lprnet_service_bench PRIVATE lprnet_service lprnet::client lprnet::core)
  target_compile_definitions(lprnet_service_bench PRIVATE
                             LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}")
  lprnet_set_warnings(lprnet_service_bench)
endif()

add_executable(lprnet_icp_bench icp_bench.cc)
target_link_libraries(lprnet_icp_bench PRIVATE lprnet::core benchmark::benchmark ${PCL_LIBRARIES})
target_include_directories(lprnet_icp_bench PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_icp_bench PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_icp_bench)
