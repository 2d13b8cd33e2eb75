# Each area of core is its own library; `lprnet::core` bundles them for the layers above.
add_library(lprnet_cloud src/cloud/point_cloud.cc src/cloud/transform.cc)
add_library(lprnet::cloud ALIAS lprnet_cloud)
target_include_directories(lprnet_cloud PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_cloud PUBLIC Eigen3::Eigen)
lprnet_set_warnings(lprnet_cloud)

add_library(lprnet_io
  src/io/byte_io.cc
  src/io/crs.cc
  src/io/formats.cc
  src/io/las.cc
  src/io/pcd.cc
  src/io/ply.cc
  src/io/raster.cc
  src/io/xyz.cc)
add_library(lprnet::io ALIAS lprnet_io)
target_link_libraries(lprnet_io PUBLIC lprnet_cloud PRIVATE PROJ::proj GDAL::GDAL ${PCL_LIBRARIES})
target_include_directories(lprnet_io PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_io PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_io)

add_library(lprnet_sim src/sim/pairs.cc src/sim/scene.cc src/sim/sim_util.cc)
add_library(lprnet::sim ALIAS lprnet_sim)
target_link_libraries(lprnet_sim PUBLIC lprnet_cloud)
lprnet_set_warnings(lprnet_sim)

add_library(lprnet_preprocess src/preprocess/csf.cc src/preprocess/filters.cc src/preprocess/unify.cc)
add_library(lprnet::preprocess ALIAS lprnet_preprocess)
target_link_libraries(lprnet_preprocess PUBLIC lprnet_cloud PRIVATE lprnet_io ${PCL_LIBRARIES})
target_include_directories(lprnet_preprocess PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_preprocess PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_preprocess)

add_library(lprnet_eval src/eval/metrics.cc src/eval/dsm_png.cc)
add_library(lprnet::eval ALIAS lprnet_eval)
target_link_libraries(lprnet_eval PUBLIC lprnet_cloud PRIVATE PNG::PNG nanoflann::nanoflann ${PCL_LIBRARIES})
target_include_directories(lprnet_eval PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_eval PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_eval)

add_library(lprnet_patch src/patch/patch.cc)
add_library(lprnet::patch ALIAS lprnet_patch)
target_include_directories(lprnet_patch PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lprnet_patch PUBLIC Eigen3::Eigen)
lprnet_set_warnings(lprnet_patch)

# The only library that includes torch; its headers never leave src/model.
add_library(lprnet_model src/model/config.cc src/model/network.cc src/model/model.cc
                         src/model/blocks.cc src/model/train.cc src/model/probe.cc)
add_library(lprnet::model ALIAS lprnet_model)
target_link_libraries(lprnet_model PUBLIC lprnet_patch lprnet_cloud
                                   PRIVATE lprnet_io lprnet_preprocess ${TORCH_LIBRARIES}
                                           nlohmann_json::nlohmann_json)
lprnet_set_warnings(lprnet_model)

add_library(lprnet_solve src/solve/se3.cc src/solve/iclk.cc src/solve/icp.cc src/solve/coarse.cc
                         src/solve/baselines.cc)
add_library(lprnet::solve ALIAS lprnet_solve)
target_link_libraries(lprnet_solve PUBLIC lprnet_model lprnet_cloud lprnet_patch PRIVATE nanoflann::nanoflann ${PCL_LIBRARIES})
target_include_directories(lprnet_solve PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(lprnet_solve PRIVATE ${PCL_DEFINITIONS})
lprnet_set_warnings(lprnet_solve)
# PCL's registration templates trip GCC 12's flow warnings inside Eigen; they are not ours.
set_source_files_properties(src/solve/baselines.cc PROPERTIES COMPILE_OPTIONS
                            "-Wno-maybe-uninitialized;-Wno-array-bounds")

add_library(lprnet_pipeline src/pipeline/register.cc src/pipeline/report.cc src/pipeline/bench.cc)
add_library(lprnet::pipeline ALIAS lprnet_pipeline)
target_link_libraries(lprnet_pipeline PUBLIC lprnet_solve lprnet_preprocess lprnet_model lprnet_cloud
                                             nlohmann_json::nlohmann_json
                                      PRIVATE lprnet_eval lprnet_io lprnet_sim)
lprnet_set_warnings(lprnet_pipeline)

add_library(lprnet_core INTERFACE)
add_library(lprnet::core ALIAS lprnet_core)
target_link_libraries(lprnet_core INTERFACE lprnet_cloud lprnet_io lprnet_sim lprnet_preprocess
                                            lprnet_eval lprnet_patch lprnet_model
                                            lprnet_solve lprnet_pipeline)

add_subdirectory(cli)
