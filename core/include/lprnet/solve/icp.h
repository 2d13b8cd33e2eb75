// Trimmed ICP, point-to-plane by default, used as the refinement after the coarse or learned
// stage. Point-to-point locks onto the scan lattice when the source was sampled like the target
// (one scan-line spacing off); distances to the target's local planes have no such minima
// (docs/BENCHMARKS.md).
#pragma once

#include <atomic>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::solve {

/// What ICP minimises: distances to the target's local planes or to its points.
enum class IcpMetric { kPlane, kPoint };

/// Refinement settings (metres).
struct IcpSettings {
  std::vector<double> max_distance_m = {8.0, 4.0, 2.0, 1.0, 0.5, 0.3};  ///< Gates, coarse to fine.
  int iterations_per_stage = 20;
  double trim = 0.9;           ///< Keep this share of the closest pairs (partial overlap).
  double min_update_m = 2e-3;  ///< Stop a stage when points move less than this,
  int patience = 0;            ///< or (when > 0) when the trimmed residual has not fallen
  double min_gain = 0.01;      ///< by this share for `patience` iterations.
  /// `patience` on a sample wider than 400 m (its box's diagonal): a survey block's fit stops
  /// improving long before its far corners stop moving by 2 mm (issue 13; 0: `patience`).
  int block_patience = 3;
  std::size_t max_points = 20000;  ///< Source points used (evenly strided).
  /// Planes (IcpTarget's normals), trimming by the plane distance: no false minima a scan-line
  /// spacing away.
  IcpMetric metric = IcpMetric::kPlane;
  /// Also solve one scale factor about the sample's centroid (a similarity transform; issue
  /// 13): photogrammetry without ground control is 0.1-1 % off in scale.
  bool estimate_scale = false;
  /// The scale is solved only at gates up to this (wider gates hold wrong pairs that a scale
  /// would fit by shrinking the source), at most max_scale_step per iteration.
  double scale_gate_m = 2.0;
  double max_scale_step = 2e-3;
  /// When it becomes true ICP stops after the current iteration (the caller abandons it).
  const std::atomic<bool>* cancel = nullptr;
};

/// Outcome of ICP.
struct IcpResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Source -> target.
  int iterations = 0;
  /// The last gate stopped because the pose settled (update below min_update_m, or no gain for
  /// `patience`, on a block `block_patience`, iterations), not on its iteration cap, too few
  /// pairs or cancellation.
  bool converged = false;
  double rmse_m = 0;  ///< Of the kept pairs at the last stage.
  std::size_t pairs = 0;
};

/// A target prepared once for several ICP runs: its centred k-d tree and its local-plane
/// normals (PCA of `normal_neighbours` points, computed on first use). One thread at a time.
class IcpTarget {
 public:
  explicit IcpTarget(const cloud::PointCloud& target, int normal_neighbours = 12);
  /// The same target with normals of another neighbourhood, sharing `other`'s k-d tree (on a
  /// survey block the tree is most of the cost); `other` may go first.
  IcpTarget(const IcpTarget& other, int normal_neighbours);
  ~IcpTarget();
  IcpTarget(const IcpTarget&) = delete;
  IcpTarget& operator=(const IcpTarget&) = delete;
  std::size_t size() const;

 private:
  friend struct IcpAccess;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Share of the source (evenly strided, at most max_points) within `distance` of the target
/// once moved by `transform`: how much of it a pose explains.
double ShareWithin(const cloud::PointCloud& source, const IcpTarget& target,
                   const Eigen::Matrix4d& transform, double distance,
                   std::size_t max_points = 20000);
/// The same share and the RMS distance of those points (NaN when none is within).
struct Inliers {
  double share = 0, rmse_m = 0;
};
Inliers InliersWithin(const cloud::PointCloud& source, const IcpTarget& target,
                      const Eigen::Matrix4d& transform, double distance,
                      std::size_t max_points = 20000);

/// How well the target's local planes pin a pose: the normal equations of point-to-plane ICP
/// over the source points within `distance` of the target, per pair, with the rotation part
/// scaled by the pairs' RMS radius so that all six directions compare (each eigenvalue 0..1).
struct PoseConstraint {
  std::size_t pairs = 0;
  double plane_rmse_m = 0;  ///< RMS distance of those pairs to the target's planes.
  /// Eigenvalues, smallest first, and the direction of the smallest (rotation x radius about
  /// the pairs' centroid, then translation; unit length).
  Eigen::Matrix<double, 6, 1> eigenvalues = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> weakest = Eigen::Matrix<double, 6, 1>::Zero();
};
PoseConstraint ConstrainPose(const cloud::PointCloud& source, const IcpTarget& target,
                             const Eigen::Matrix4d& transform, double distance,
                             std::size_t max_points = 20000);

/// Refines `initial` (source -> target); both clouds in metres, any magnitude (centred inside).
IcpResult RefineIcp(const cloud::PointCloud& source, const IcpTarget& target,
                    const Eigen::Matrix4d& initial, const IcpSettings& settings = {});
/// The same against a cloud prepared for this one run.
IcpResult RefineIcp(const cloud::PointCloud& source, const cloud::PointCloud& target,
                    const Eigen::Matrix4d& initial, const IcpSettings& settings = {});

}  // namespace lprnet::solve
