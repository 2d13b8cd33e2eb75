// Heavy dependencies behind modules loaded on first use (lprnet-pcl.so: PCL's PCD I/O and the
// PCL baselines; lprnet-gdal.so: GDAL's rasters; lprnet-torch.so: the network). Linking PCL
// (VTK with it) and GDAL costs ~0.25 s of dynamic loading at every start, paid now only by the
// runs that read a PCD or GeoTIFF or run a PCL baseline. Internal.
#pragma once

#include <string>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/solve/baselines.h"

namespace lprnet::detail {

/// Opens lprnet-<name>.so and returns its `symbol` (cached; never closed). Searched in
/// $LPRNET_MODULE_DIR, beside the executable, in ../lib/lprnet from it, then the build tree.
/// Throws std::runtime_error naming the file and the loader's reason.
void* ModuleSymbol(const std::string& name, const char* symbol);

/// What lprnet-pcl.so offers.
struct PclModule {
  void (*write_pcd)(const std::string& path, const cloud::PointCloud& cloud);
  solve::BaselineResult (*run_baseline)(solve::Baseline method, const cloud::PointCloud& source,
                                        const cloud::PointCloud& target,
                                        const Eigen::Matrix4d& initial,
                                        const solve::BaselineSettings& settings);
};

/// What lprnet-gdal.so offers.
struct GdalModule {
  cloud::PointCloud (*read_geotiff)(const std::string& path);
};

const PclModule& Pcl();
const GdalModule& Gdal();

}  // namespace lprnet::detail
