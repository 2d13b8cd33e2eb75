// The one adapter from lprnet clouds to PCL's. Internal, header-only; only the .cc files that
// call PCL include it, so PCL's headers stay out of every public header.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::detail {

/// PCL works in float32: the points relative to `origin` (a centroid), so millimetres survive.
inline pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const cloud::PointCloud& c,
                                                 const Eigen::Vector3d& origin) {
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  out->resize(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d d = c.xyz[i] - origin;
    (*out)[i] = pcl::PointXYZ(static_cast<float>(d.x()), static_cast<float>(d.y()),
                              static_cast<float>(d.z()));
  }
  return out;
}

}  // namespace lprnet::detail
