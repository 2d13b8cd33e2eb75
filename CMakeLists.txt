cmake_minimum_required(VERSION 3.22)
# C is enabled because Debian's VTK config (pulled in by PCL) needs MPI::MPI_C.
project(lprnet VERSION 0.1.0 DESCRIPTION "LiDAR / photogrammetry point-cloud registration"
        LANGUAGES C CXX)

option(LPRNET_BUILD_TESTS "Build the GoogleTest suites" ON)
option(LPRNET_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(LPRNET_BUILD_SERVICE "Build the gRPC proto library, server and client" ON)
option(LPRNET_FUZZ "Build only the libFuzzer targets (needs clang)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# PIC everywhere: the CLI's torch plugin (a shared module) is linked from the static libraries.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  message(STATUS "No build type given; use -DCMAKE_BUILD_TYPE=Release for speed")
endif()

find_program(LPRNET_CCACHE ccache)
if(LPRNET_CCACHE)
  set(CMAKE_C_COMPILER_LAUNCHER ${LPRNET_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${LPRNET_CCACHE})
endif()
find_program(LPRNET_LLD ld.lld)
if(LPRNET_LLD)
  add_link_options(-fuse-ld=lld)  # links in under a second instead of ~4 s with bfd
endif()

include(cmake/lprnet_warnings.cmake)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PROJ CONFIG REQUIRED)

if(LPRNET_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()

find_package(GDAL CONFIG REQUIRED)
find_package(PCL 1.13 REQUIRED COMPONENTS common io kdtree search filters features registration
                                           sample_consensus)
find_package(PNG REQUIRED)
find_package(nanoflann CONFIG REQUIRED)  # header-only k-d tree behind ICP and the metrics
find_package(Torch REQUIRED)
# libtorch's OpenMP runtime (libgomp), for the per-thread team size of the tiled learned solve.
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(spdlog REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# The model shipped in the repository; binaries fall back to it when no model is named.
set(LPRNET_DEFAULT_MODEL_DIR ${CMAKE_SOURCE_DIR}/models/default/5)
add_subdirectory(core)
if(LPRNET_BUILD_SERVICE)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  find_package(prometheus-cpp CONFIG REQUIRED)
  add_subdirectory(proto)
  add_subdirectory(server)
  add_subdirectory(client)
endif()
if(LPRNET_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(LPRNET_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests/bench)
endif()
