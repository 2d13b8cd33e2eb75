# Each area of core is its own library; `lprnet::core` bundles them for the layers above.
add_library(lprnet_cloud src/cloud/point_cloud.cc src/cloud/transform.cc src/cloud/raster.cc
                         src/cloud/parallel.cc)
add_library(lprnet::cloud ALIAS lprnet_cloud)
target_include_directories(lprnet_cloud PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_cloud PUBLIC Eigen3::Eigen)
lprnet_set_warnings(lprnet_cloud)

# The loader of the modules below (common/modules.h): PCL and GDAL cost ~0.25 s of dynamic
# loading at every start, so only the runs that need them load them.
set(LPRNET_MODULE_DIR ${CMAKE_BINARY_DIR}/modules CACHE INTERNAL "Where the build puts modules")
add_library(lprnet_modules src/common/modules.cc)
target_link_libraries(lprnet_modules PUBLIC lprnet_cloud PRIVATE ${CMAKE_DL_LIBS})
target_include_directories(lprnet_modules PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(lprnet_modules PRIVATE LPRNET_BUILD_MODULE_DIR="${LPRNET_MODULE_DIR}")
lprnet_set_warnings(lprnet_modules)

add_library(lprnet_io
  src/io/byte_io.cc
  src/io/crs.cc
  src/io/formats.cc
  src/io/las.cc
  src/io/laz.cc
  src/io/laz_coder.cc
  src/io/laz_items.cc
  src/io/pcd_reader.cc
  src/io/ply.cc
  src/io/xyz.cc)
add_library(lprnet::io ALIAS lprnet_io)
target_link_libraries(lprnet_io PUBLIC lprnet_cloud PRIVATE lprnet_modules PROJ::proj)
lprnet_set_warnings(lprnet_io)

add_library(lprnet_sim src/sim/pairs.cc src/sim/scene.cc src/sim/sim_util.cc)
add_library(lprnet::sim ALIAS lprnet_sim)
target_link_libraries(lprnet_sim PUBLIC lprnet_cloud PRIVATE lprnet_io)
lprnet_set_warnings(lprnet_sim)

add_library(lprnet_preprocess src/preprocess/csf.cc src/preprocess/filters.cc src/preprocess/side.cc
                              src/preprocess/unify.cc)
add_library(lprnet::preprocess ALIAS lprnet_preprocess)
target_link_libraries(lprnet_preprocess PUBLIC lprnet_cloud PRIVATE lprnet_io nanoflann::nanoflann)
lprnet_set_warnings(lprnet_preprocess)

add_library(lprnet_eval src/eval/metrics.cc src/eval/dsm_png.cc)
add_library(lprnet::eval ALIAS lprnet_eval)
target_link_libraries(lprnet_eval PUBLIC lprnet_cloud PRIVATE lprnet_io PNG::PNG nanoflann::nanoflann)
lprnet_set_warnings(lprnet_eval)

# Patching, and cutting clouds into network blocks (torch-free: the bench tiles with it too).
add_library(lprnet_patch src/patch/patch.cc src/model/blocks.cc src/model/repository.cc)
add_library(lprnet::patch ALIAS lprnet_patch)
target_include_directories(lprnet_patch PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_patch PUBLIC lprnet_cloud Eigen3::Eigen)
lprnet_set_warnings(lprnet_patch)

# The classical solvers: SE(3), ICP, the coarse search; the baselines through the PCL module.
# Torch-free and PCL-free.
add_library(lprnet_solve src/solve/se3.cc src/solve/icp.cc src/solve/coarse.cc
                         src/solve/surface.cc src/solve/baseline_names.cc src/solve/learned.cc)
add_library(lprnet::solve ALIAS lprnet_solve)
target_link_libraries(lprnet_solve PUBLIC lprnet_cloud PRIVATE lprnet_modules nanoflann::nanoflann)
lprnet_set_warnings(lprnet_solve)

# The chain, its reports and the benchmark harness. Torch-free: the learned stage arrives as a
# solve::LearnedSolver.
add_library(lprnet_pipeline src/pipeline/register.cc src/pipeline/quality.cc src/pipeline/report.cc
            src/pipeline/bench.cc src/pipeline/quality_bench.cc src/pipeline/piecewise.cc)
add_library(lprnet::pipeline ALIAS lprnet_pipeline)
target_link_libraries(lprnet_pipeline PUBLIC lprnet_solve lprnet_preprocess lprnet_io lprnet_cloud
                                             nlohmann_json::nlohmann_json
                                      PRIVATE lprnet_eval lprnet_sim lprnet_patch)
lprnet_set_warnings(lprnet_pipeline)

# Everything but the network: what the CLI, the classical tests and the benchmarks link.
add_library(lprnet_core INTERFACE)
add_library(lprnet::core ALIAS lprnet_core)
target_link_libraries(lprnet_core INTERFACE lprnet_cloud lprnet_io lprnet_sim lprnet_preprocess
                                            lprnet_eval lprnet_patch lprnet_solve lprnet_pipeline)

# The network, its trainer and the feature-metric IC-LK: the only library that links torch; its
# headers never leave src/model.
add_library(lprnet_learned src/model/config.cc src/model/network.cc src/model/model.cc
                           src/model/train.cc src/model/probe.cc
                           src/solve/iclk.cc)
add_library(lprnet::learned ALIAS lprnet_learned)
target_link_libraries(lprnet_learned PUBLIC lprnet_solve lprnet_patch lprnet_cloud
                                     PRIVATE lprnet_io lprnet_preprocess lprnet_sim ${TORCH_LIBRARIES}
                                             ${OpenMP_CXX_LIBRARIES} nlohmann_json::nlohmann_json)
lprnet_set_warnings(lprnet_learned)



# The modules (common/modules.h). Each holds private copies of the static libraries it uses;
# only its entry point is exported.
function(lprnet_module target name)
  add_library(${target} MODULE ${ARGN})
  set_target_properties(${target} PROPERTIES PREFIX "" OUTPUT_NAME lprnet-${name}
                                             LIBRARY_OUTPUT_DIRECTORY ${LPRNET_MODULE_DIR})
  target_link_options(${target} PRIVATE -Wl,--exclude-libs,ALL)
  lprnet_set_warnings(${target})
endfunction()
lprnet_module(lprnet_pcl_module pcl src/modules/pcl_module.cc src/io/pcd.cc src/solve/baselines.cc)
target_link_libraries(lprnet_pcl_module PRIVATE lprnet_solve lprnet_io lprnet_cloud ${PCL_LIBRARIES})
target_include_directories(lprnet_pcl_module PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_pcl_module PRIVATE ${PCL_DEFINITIONS})
# PCL's registration templates trip GCC 12's flow warnings inside Eigen; they are not ours.
set_source_files_properties(src/solve/baselines.cc PROPERTIES COMPILE_OPTIONS
                            "-Wno-maybe-uninitialized;-Wno-array-bounds")
lprnet_module(lprnet_gdal_module gdal src/modules/gdal_module.cc src/io/raster.cc)
target_link_libraries(lprnet_gdal_module PRIVATE lprnet_io lprnet_cloud GDAL::GDAL)
# Every binary that reads files or runs baselines depends on these being built.
add_custom_target(lprnet_modules_built DEPENDS lprnet_pcl_module lprnet_gdal_module)

add_subdirectory(cli)
