add_executable(lprnet main.cc commands_io.cc commands_prep.cc commands_model.cc commands_register.cc commands_bench.cc
                      cli_util.cc)
target_link_libraries(lprnet PRIVATE lprnet::core CLI11::CLI11 nlohmann_json::nlohmann_json
                                     spdlog::spdlog)
lprnet_set_warnings(lprnet)
# The embedded default model shipped in the repository (models/default/1).
target_compile_definitions(lprnet PRIVATE LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}"
                                          LPRNET_BENCH_DATA="${CMAKE_SOURCE_DIR}/tests/data")
