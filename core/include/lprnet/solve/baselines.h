// The classical comparison methods of the paper behind one call: PCL's ICP (point-to-point and
// point-to-plane), GICP, NDT and FPFH + RANSAC (prerejective sample consensus), and Fast and
// Robust ICP (Zhang et al. 2022: Welsch kernel with Anderson acceleration), written here.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::solve {

/// Settings shared by the baselines (metres).
struct BaselineSettings {
  double voxel_m = 0.5;         ///< Both clouds are voxel-downsampled first.
  double max_distance_m = 2.0;  ///< Correspondence gate (ICP family).
  int iterations = 60;
  double normal_radius_m = 1.5;   ///< Normals (point-to-plane, FPFH).
  double feature_radius_m = 5.0;  ///< FPFH support.
  int ransac_iterations = 20000;
  double ransac_voxel_m = 1.5;  ///< FPFH + RANSAC work on this coarser grid.
  double ndt_resolution_m = 2.0;
};

/// Outcome of a baseline.
struct BaselineResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Source -> target.
  int iterations = 0;  ///< Run, as the method counted them (RANSAC: all of its draws).
  bool converged = false;
};

/// The classical methods.
enum class Baseline { kIcp, kIcpPlane, kGicp, kNdt, kFpfhRansac, kRobustIcp };
/// Its name on the command line and the wire: icp, icp-plane, gicp, ndt, fpfh-ransac, robust-icp.
const char* BaselineName(Baseline method);

/// Runs one baseline from `initial`; clouds in metres at any magnitude (centred inside).
/// Throws std::invalid_argument when too few points are left after voxelling.
BaselineResult RunBaseline(Baseline method, const cloud::PointCloud& source,
                           const cloud::PointCloud& target, const Eigen::Matrix4d& initial,
                           const BaselineSettings& settings = {});

}  // namespace lprnet::solve
