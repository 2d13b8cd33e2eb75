# Tests that need real data read it from LPRNET_DATA_DIR (default: tests/data, kept in the
# repository) and fail, never skip, when it is missing.
set(LPRNET_DATA_DIR "${CMAKE_SOURCE_DIR}/tests/data" CACHE PATH "Real point clouds for tests")
# The independent LAZ decoder the tests compare against (npm laz-perf@0.0.7, installed there by
# setup.sh); the LAZ tests fail, never skip, without it.
set(LPRNET_LAZPERF_DIR "${CMAKE_SOURCE_DIR}/.cache/lazperf" CACHE PATH "npm prefix of laz-perf")

# Everything but the network: no torch is linked or loaded, so one process per test is cheap.
add_executable(lprnet_core_tests
  core/cloud_test.cc
  core/las_roundtrip_test.cc
  core/malformed_input_test.cc
  core/formats_test.cc
  core/real_data_test.cc
  core/cli_test.cc
  core/csf_test.cc
  core/unify_test.cc
  core/filters_test.cc
  core/sim_test.cc
  core/metrics_test.cc
  core/patch_test.cc
  core/se3_test.cc
  core/icp_test.cc
  core/surface_test.cc
  core/baseline_test.cc
  core/coarse_test.cc
  core/register_test.cc
  core/piecewise_test.cc
  core/quality_test.cc
  core/laz_test.cc)
target_link_libraries(lprnet_core_tests PRIVATE lprnet::core GTest::gtest_main
                                                nlohmann_json::nlohmann_json)
# laz_test reaches the codec's internals (core/src/io) to forge broken chunk tables.
target_include_directories(lprnet_core_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
                                                     ${CMAKE_SOURCE_DIR}/core/src)
target_compile_definitions(lprnet_core_tests PRIVATE
  LPRNET_DATA_DIR="${LPRNET_DATA_DIR}"
  LPRNET_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  LPRNET_LAZPERF_DIR="${LPRNET_LAZPERF_DIR}"
  LPRNET_CLI="$<TARGET_FILE:lprnet>")
add_dependencies(lprnet_core_tests lprnet lprnet_torch lprnet_modules_built)
lprnet_set_warnings(lprnet_core_tests)
# The filters written here against PCL's (an oracle binary of its own).
add_executable(lprnet_pcl_oracle_tests core/pcl_oracle_test.cc)
target_link_libraries(lprnet_pcl_oracle_tests PRIVATE lprnet::core GTest::gtest_main ${PCL_LIBRARIES})
target_include_directories(lprnet_pcl_oracle_tests PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_pcl_oracle_tests PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_pcl_oracle_tests)
add_test(NAME lprnet_pcl_oracle_tests COMMAND lprnet_pcl_oracle_tests)
# Regenerates tests/fuzz/corpus with lprnet's own writer.
add_executable(lprnet_fuzz_seeds fuzz/make_seeds.cc)
target_link_libraries(lprnet_fuzz_seeds PRIVATE lprnet::io)

include(GoogleTest)
gtest_discover_tests(lprnet_core_tests DISCOVERY_TIMEOUT 30)

# The torch-linked suite is one ctest test: every torch process pays ~0.5 s to start.
add_executable(lprnet_model_tests model/chamfer_test.cc model/model_test.cc model/train_test.cc
                                  model/iclk_test.cc model/learned_chain_test.cc)
target_link_libraries(lprnet_model_tests PRIVATE lprnet::core lprnet::learned GTest::gtest_main
                                                 ${TORCH_LIBRARIES})
target_include_directories(lprnet_model_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}/core/src/model)
target_compile_definitions(lprnet_model_tests PRIVATE LPRNET_DATA_DIR="${LPRNET_DATA_DIR}"
                           LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}")
lprnet_set_warnings(lprnet_model_tests)
add_dependencies(lprnet_model_tests lprnet_modules_built)
# Three entries: `ctest -j2` runs the five longest trainings (two entries) beside the rest (326 s
# in one process on a slow 2-core machine, 2026-12-21), and the sanitizer pass leaves the two
# training entries out (label `long`, tests/long_tests.cmake) while it runs every other model test.
set(LPRNET_SOFT_TRAINING_TESTS
    "Train.LkObjectiveTrainsTheSolverItServes:Train.SoftPatchesTrainWithTheAnchorObjective")
set(LPRNET_TRAINING_TESTS
    "Train.PoseTrainingPutsTheProbeMinimumAtZero:Train.AnchorObjectiveTrainsAnAnchoredModel:Train.LossFallsForEachObjective")
add_test(NAME lprnet_model_tests
         COMMAND lprnet_model_tests
                 --gtest_filter=-${LPRNET_SOFT_TRAINING_TESTS}:${LPRNET_TRAINING_TESTS})
add_test(NAME lprnet_model_tests_training COMMAND lprnet_model_tests
                                                  --gtest_filter=${LPRNET_TRAINING_TESTS})
add_test(NAME lprnet_model_tests_soft_training COMMAND lprnet_model_tests
                                                       --gtest_filter=${LPRNET_SOFT_TRAINING_TESTS})
set_tests_properties(lprnet_model_tests lprnet_model_tests_training
                     lprnet_model_tests_soft_training PROPERTIES TIMEOUT 1500)
set_tests_properties(lprnet_model_tests_training lprnet_model_tests_soft_training
                     PROPERTIES LABELS long COST 175)
# Seconds on a slow 2-core machine: a fresh build folder has no measured costs, and ctest then
# starts the longest first instead of leaving one to run alone at the end.
set_tests_properties(lprnet_model_tests PROPERTIES COST 60)

if(LPRNET_BUILD_SERVICE)
  add_executable(lprnet_server_tests server/server_process_test.cc server/service_test.cc)
  target_link_libraries(lprnet_server_tests PRIVATE lprnet_service lprnet::client
                                                    lprnet::client_fanout lprnet::core
                                                    lprnet::learned
                                                    nlohmann_json::nlohmann_json GTest::gtest_main)
  target_include_directories(lprnet_server_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(lprnet_server_tests PRIVATE LPRNET_SERVER="$<TARGET_FILE:lprnet-server>"
                             LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}"
                             LPRNET_CLI="$<TARGET_FILE:lprnet>"
                             LPRNET_CLIENT="$<TARGET_FILE:lprnet-client>"
                             LPRNET_TEST_CERTS="${CMAKE_CURRENT_SOURCE_DIR}/server/certs"
                             LPRNET_DATA_DIR="${LPRNET_DATA_DIR}")
  add_dependencies(lprnet_server_tests lprnet-server lprnet-client lprnet)
  lprnet_set_warnings(lprnet_server_tests)
  gtest_discover_tests(lprnet_server_tests DISCOVERY_TIMEOUT 30)

  # The Python client against a real server, with Debian's python3 (grpcio, protobuf, numpy).
  find_program(LPRNET_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
  add_test(NAME Python.ClientAgainstARealServer
           COMMAND ${LPRNET_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/client/python_client_test.py)
  set_tests_properties(Python.ClientAgainstARealServer PROPERTIES TIMEOUT 900 ENVIRONMENT
    "LPRNET_BUILD=${CMAKE_BINARY_DIR};LPRNET_DATA_DIR=${LPRNET_DATA_DIR};PYTHONPATH=${CMAKE_BINARY_DIR}/python"
    LABELS long COST 60)
endif()
# After the discovered tests' own include files, so that it can label them.
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/long_tests.cmake)

# The Kubernetes manifests, rendered and checked offline (kustomize and kubernetes-models from
# npm, installed by setup.sh into LPRNET_K8S_TOOLS_DIR); fails, never skips, without them.
set(LPRNET_K8S_TOOLS_DIR "${CMAKE_SOURCE_DIR}/.cache/k8s" CACHE PATH "npm prefix of the manifest check")
find_program(LPRNET_NODE node REQUIRED)
add_test(NAME Deploy.ManifestsValidate
         COMMAND ${LPRNET_NODE} ${CMAKE_SOURCE_DIR}/deploy/check/check.js
                 --modules ${LPRNET_K8S_TOOLS_DIR}/node_modules)
add_test(NAME Deploy.BrokenManifestsAreRefused
         COMMAND ${LPRNET_NODE} ${CMAKE_SOURCE_DIR}/deploy/check/check.js
                 --modules ${LPRNET_K8S_TOOLS_DIR}/node_modules ${CMAKE_CURRENT_SOURCE_DIR}/deploy/broken)
set_tests_properties(Deploy.BrokenManifestsAreRefused PROPERTIES PASS_REGULAR_EXPRESSION
  "replicas must be integer.*undeclared volume scratch.*selects no pod template.*no Deployment lprnet-serving")
