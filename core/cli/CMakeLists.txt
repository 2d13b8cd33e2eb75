# `lprnet` links neither torch nor PCL nor GDAL: the network's commands and the learned solver
# live in the module lprnet-torch.so (torch_plugin.h), PCD, GeoTIFF and the PCL baselines in
# lprnet-pcl.so and lprnet-gdal.so, each loaded only when a command needs it.
add_executable(lprnet main.cc commands_io.cc commands_prep.cc commands_register.cc
                      commands_bench.cc cli_util.cc torch_plugin.cc)
target_link_libraries(lprnet PRIVATE lprnet::core lprnet_modules CLI11::CLI11
                                     nlohmann_json::nlohmann_json)
lprnet_set_warnings(lprnet)
# The embedded default model shipped in the repository (models/default/5) and the bench's data,
# defined only where they are read: an absolute path in a command line makes ccache's direct
# mode miss in another checkout (the image's build stage reuses this build's cache from /src).
set_source_files_properties(cli_util.cc PROPERTIES
                            COMPILE_DEFINITIONS LPRNET_DEFAULT_MODEL="${LPRNET_DEFAULT_MODEL_DIR}")
set_source_files_properties(commands_bench.cc PROPERTIES
                            COMPILE_DEFINITIONS LPRNET_BENCH_DATA="${CMAKE_SOURCE_DIR}/tests/data")

lprnet_module(lprnet_torch torch torch_plugin_main.cc commands_model.cc cli_util.cc)
target_link_libraries(lprnet_torch PRIVATE lprnet::learned lprnet::core CLI11::CLI11
                                           nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
add_dependencies(lprnet lprnet_torch lprnet_modules_built)
