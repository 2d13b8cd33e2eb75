add_executable(lprnet_io_bench io_bench.cc)
target_link_libraries(lprnet_io_bench PRIVATE lprnet::core benchmark::benchmark)
lprnet_set_warnings(lprnet_io_bench)

add_executable(lprnet_laz_bench laz_bench.cc)
target_link_libraries(lprnet_laz_bench PRIVATE lprnet::core)
target_compile_definitions(lprnet_laz_bench PRIVATE LPRNET_DATA_DIR="${LPRNET_DATA_DIR}"
                           LPRNET_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                           LPRNET_LAZPERF_DIR="${LPRNET_LAZPERF_DIR}")
lprnet_set_warnings(lprnet_laz_bench)

add_executable(lprnet_csf_bench csf_bench.cc)
target_link_libraries(lprnet_csf_bench PRIVATE lprnet::core)
lprnet_set_warnings(lprnet_csf_bench)

add_executable(lprnet_model_bench model_bench.cc)
target_link_libraries(lprnet_model_bench PRIVATE lprnet::core lprnet::learned benchmark::benchmark
                                                 ${TORCH_LIBRARIES})
target_include_directories(lprnet_model_bench PRIVATE ${CMAKE_SOURCE_DIR}/core/src/model)
lprnet_set_warnings(lprnet_model_bench)

if(LPRNET_BUILD_SERVICE)
  add_executable(lprnet_service_bench service_bench.cc)
  target_link_libraries(lprnet_service_bench PRIVATE lprnet_service lprnet::client lprnet::core
                                                     lprnet::learned)
  target_compile_definitions(lprnet_service_bench PRIVATE
                             LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}")
  lprnet_set_warnings(lprnet_service_bench)
  add_dependencies(lprnet_service_bench lprnet_modules_built)
  add_executable(lprnet_load_bench load_bench.cc)
  target_link_libraries(lprnet_load_bench PRIVATE lprnet::client lprnet::core)
  target_include_directories(lprnet_load_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests)
  target_compile_definitions(lprnet_load_bench PRIVATE LPRNET_SERVER="$<TARGET_FILE:lprnet-server>")
  lprnet_set_warnings(lprnet_load_bench)
  add_dependencies(lprnet_load_bench lprnet-server lprnet_modules_built)
endif()

add_executable(lprnet_icp_bench icp_bench.cc)
target_link_libraries(lprnet_icp_bench PRIVATE lprnet::core benchmark::benchmark ${PCL_LIBRARIES})
target_include_directories(lprnet_icp_bench PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_icp_bench PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_icp_bench)

foreach(b lprnet_io_bench lprnet_csf_bench lprnet_model_bench lprnet_icp_bench)
  add_dependencies(${b} lprnet_modules_built)
endforeach()

add_executable(lprnet_scale_bench scale_bench.cc)
target_link_libraries(lprnet_scale_bench PRIVATE lprnet::core)
lprnet_set_warnings(lprnet_scale_bench)

# Piecewise against rigid on bending generated blocks (issue 13), with the truth's errors.
add_executable(lprnet_piecewise_bench piecewise_bench.cc)
target_link_libraries(lprnet_piecewise_bench PRIVATE lprnet::core)
lprnet_set_warnings(lprnet_piecewise_bench)
