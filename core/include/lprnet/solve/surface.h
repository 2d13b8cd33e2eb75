// Least-squares surface matching of a 2.5-D source (a photogrammetric surface model) against
// the target's top surface: the source's heights are compared with the target's DSM, which is
// what the two have in common. Point-to-plane ICP against every LiDAR return (walls, ground
// under canopy, mid-canopy) pulls a blurred surface sideways; heights against heights do not.
#pragma once

#include <atomic>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::solve {

/// Settings of the surface matching (metres).
struct SurfaceMatchSettings {
  double cell_m = 0.5;    ///< Finest DSM cell of the target (highest return per cell).
  int levels = 3;         ///< DSMs of cell_m * 4, * 2, * 1, each with its gate doubled alike.
  int smooth_passes = 1;  ///< 3 x 3 mean passes over the DSM (photogrammetric DSMs are smooth).
  int iterations = 20;    ///< Gauss-Newton steps at most, per level.
  double huber_m = 0.15;  ///< Residuals beyond this weigh less (Huber).
  double gate_m = 1.0;    ///< Finest level: residuals beyond this are outliers (changes, errors).
  double min_update_m = 5e-4;      ///< Stop when points move less than this.
  std::size_t max_points = 40000;  ///< Source points used (evenly strided).
  /// Also solve one scale about the sample's centroid (a similarity; issue 13), at most
  /// max_scale_step per step, on samples wider than scale_min_radius_m (RMS horizontal radius
  /// about their centroid; 50 m: a ~120 m square): there the heights' slopes and relief carry
  /// it without point matches, where on a 60 m tile edges blurred by the photogrammetry bias it
  /// (surface protocol: median 1 383 ppm off; docs/BENCHMARKS.md).
  bool estimate_scale = false;
  double max_scale_step = 2e-3;
  double scale_min_radius_m = 50;
  /// Automatic use needs a source at least this dense (points per m^2 of its footprint):
  /// sparser ones sample the DSM's edges too coarsely and ICP's planes do better.
  double min_density = 2.0;
  const std::atomic<bool>* cancel = nullptr;
};

/// Outcome of the surface matching.
struct SurfaceMatchResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Source -> target.
  int iterations = 0;
  bool converged = false;  ///< Stopped on a small update, not on the iteration cap.
  std::size_t used = 0;    ///< Source points over the DSM within the gate at the end.
  double rmse_m = 0;       ///< RMS height residual of those points.
};

/// Points per square metre of a cloud's footprint (its occupied 1 m cells; coordinates in m).
double PointsPerSquareMetre(const cloud::PointCloud& cloud);

/// Refines `initial` (source -> target) by minimising robust height residuals z - DSM(x, y) of
/// the moved source over the target's DSM, in 6 degrees of freedom. Throws
/// std::invalid_argument when the target is empty.
SurfaceMatchResult MatchSurface(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                const Eigen::Matrix4d& initial,
                                const SurfaceMatchSettings& settings = {});

}  // namespace lprnet::solve
