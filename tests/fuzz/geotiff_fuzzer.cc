// Arbitrary bytes as a GeoTIFF DSM through the GDAL module's reader: cells as points, or
// IoError; never a crash, a hang or an allocation that follows a declared raster size.
#include "../../core/src/modules/gdal_impl.h"
#include "file_fuzzer.h"
#include "lprnet/io/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    lprnet::detail::ReadGeoTiffWithGdal(lprnet::fuzz::AsFile(data, size, ".tif")).CheckConsistent();
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
