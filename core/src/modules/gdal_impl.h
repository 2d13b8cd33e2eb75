// What the GDAL module implements (io/raster.cc). Internal.
#pragma once

#include <string>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::detail {

cloud::PointCloud ReadGeoTiffWithGdal(const std::string& path);

}  // namespace lprnet::detail
