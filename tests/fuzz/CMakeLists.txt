# libFuzzer targets for the parsers, built on their own (-DLPRNET_FUZZ=ON with clang) so the
# sanitiser flags never touch the main build. Seeds: tests/fuzz/corpus (LAS), corpus_laz and
# tests/fuzz/corpus_<target> for the others.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "LPRNET_FUZZ needs clang (CXX=clang++)")
endif()
set(LPRNET_CORE ${CMAKE_SOURCE_DIR}/core)
set(LPRNET_FUZZ_FLAGS -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
# The readers under test, with the sanitisers (the fuzzer's own flag only on the targets).
add_library(lprnet_fuzz_core STATIC
  ${LPRNET_CORE}/src/cloud/parallel.cc
  ${LPRNET_CORE}/src/cloud/point_cloud.cc
  ${LPRNET_CORE}/src/cloud/transform.cc
  ${LPRNET_CORE}/src/io/byte_io.cc
  ${LPRNET_CORE}/src/io/crs.cc
  ${LPRNET_CORE}/src/io/las.cc
  ${LPRNET_CORE}/src/io/laz.cc
  ${LPRNET_CORE}/src/io/laz_coder.cc
  ${LPRNET_CORE}/src/io/laz_items.cc
  ${LPRNET_CORE}/src/io/pcd_reader.cc
  ${LPRNET_CORE}/src/io/ply.cc
  ${LPRNET_CORE}/src/io/xyz.cc
  ${LPRNET_CORE}/src/sim/pairs.cc
  ${LPRNET_CORE}/src/sim/sim_util.cc)
target_include_directories(lprnet_fuzz_core PUBLIC ${LPRNET_CORE}/include)
target_compile_options(lprnet_fuzz_core PRIVATE -g -O1 -fsanitize=fuzzer-no-link,address,undefined
                                                -fno-sanitize-recover=undefined)
target_link_libraries(lprnet_fuzz_core PUBLIC Eigen3::Eigen PROJ::proj)
# The wire's chunk assembler, with the points.proto code generated here.
find_package(Protobuf REQUIRED)
set(LPRNET_FUZZ_PROTO ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${LPRNET_FUZZ_PROTO})
add_custom_command(
  OUTPUT ${LPRNET_FUZZ_PROTO}/lprnet/v1/points.pb.cc ${LPRNET_FUZZ_PROTO}/lprnet/v1/points.pb.h
  COMMAND protobuf::protoc -I${CMAKE_SOURCE_DIR}/proto --cpp_out=${LPRNET_FUZZ_PROTO}
          ${CMAKE_SOURCE_DIR}/proto/lprnet/v1/points.proto
  DEPENDS ${CMAKE_SOURCE_DIR}/proto/lprnet/v1/points.proto VERBATIM)
target_sources(lprnet_fuzz_core PRIVATE ${LPRNET_FUZZ_PROTO}/lprnet/v1/points.pb.cc
                                        ${CMAKE_SOURCE_DIR}/proto/wire.cc)
target_include_directories(lprnet_fuzz_core PUBLIC ${LPRNET_FUZZ_PROTO}
                                                   ${CMAKE_SOURCE_DIR}/proto/include)
target_link_libraries(lprnet_fuzz_core PUBLIC protobuf::libprotobuf)
# The GDAL module's reader: our code instrumented, GDAL's parser as Debian built it (a crash
# inside it still stops the fuzzer).
find_package(GDAL CONFIG REQUIRED)
add_library(lprnet_fuzz_modules STATIC ${LPRNET_CORE}/src/io/raster.cc)
target_compile_options(lprnet_fuzz_modules PRIVATE -g -O1 -fsanitize=fuzzer-no-link,address,undefined
                                                   -fno-sanitize-recover=undefined)
target_link_libraries(lprnet_fuzz_modules PUBLIC lprnet_fuzz_core GDAL::GDAL)
foreach(target las_fuzzer laz_fuzzer ply_fuzzer xyz_fuzzer transform_fuzzer chunk_fuzzer pcd_fuzzer
               geotiff_fuzzer)
  add_executable(${target} ${target}.cc)
  target_compile_options(${target} PRIVATE ${LPRNET_FUZZ_FLAGS})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${target} PRIVATE lprnet_fuzz_core)
endforeach()
target_link_libraries(geotiff_fuzzer PRIVATE lprnet_fuzz_modules)
