// The baselines' names, and the call that loads the PCL module that runs them.
#include "../common/modules.h"
#include "lprnet/solve/baselines.h"

namespace lprnet::solve {

const char* BaselineName(Baseline b) {
  switch (b) {
    case Baseline::kIcp:
      return "icp";
    case Baseline::kIcpPlane:
      return "icp-plane";
    case Baseline::kGicp:
      return "gicp";
    case Baseline::kNdt:
      return "ndt";
    case Baseline::kFpfhRansac:
      return "fpfh-ransac";
    case Baseline::kRobustIcp:
      return "robust-icp";
  }
  return "?";
}

BaselineResult RunBaseline(Baseline method, const cloud::PointCloud& source,
                           const cloud::PointCloud& target, const Eigen::Matrix4d& initial,
                           const BaselineSettings& settings) {
  return detail::Pcl().run_baseline(method, source, target, initial, settings);
}

}  // namespace lprnet::solve
