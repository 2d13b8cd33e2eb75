// What the PCL module implements (io/pcd.cc: the PCD writer; solve/baselines.cc). Internal.
#pragma once

#include <string>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/solve/baselines.h"

namespace lprnet::detail {

void WritePcdWithPcl(const std::string& path, const cloud::PointCloud& cloud);
solve::BaselineResult RunBaselineWithPcl(solve::Baseline method, const cloud::PointCloud& source,
                                         const cloud::PointCloud& target,
                                         const Eigen::Matrix4d& initial,
                                         const solve::BaselineSettings& settings);

}  // namespace lprnet::detail
