// lprnet-gdal.so: GeoTIFF (any GDAL raster) DSMs.
#include "../common/modules.h"
#include "gdal_impl.h"

extern "C" __attribute__((visibility("default"))) const lprnet::detail::GdalModule*
lprnet_gdal_module_v1() {
  static const lprnet::detail::GdalModule m{&lprnet::detail::ReadGeoTiffWithGdal};
  return &m;
}
