// The quality verdict of a registration: measured figures (overlap, inliers before and after,
// their residual, how well the planes pin the pose, the coarse stage's margin) and the rules
// that turn them into good / uncertain / failed. Thresholds are calibrated on positive and
// negative pairs (`lprnet bench --protocol quality`, docs/BENCHMARKS.md).
#pragma once

#include <limits>
#include <string>
#include <vector>

namespace lprnet::pipeline {

enum class Verdict { kGood, kUncertain, kFailed };
/// "good" | "uncertain" | "failed"; the parser throws std::invalid_argument on other names.
const char* VerdictName(Verdict verdict);
Verdict ParseVerdict(const std::string& name);
/// The verdict is at least as good as `floor` (good > uncertain > failed).
bool AtLeast(Verdict verdict, Verdict floor);

/// The rules. `good` needs every good_* bound; any failed_* bound makes it `failed`.
struct QualitySettings {
  double inlier_distance_m = 0.5;  ///< A source point within this of the target is an inlier.
  double footprint_cell_m = 2.0;   ///< Grid of the footprints whose overlap is measured.
  /// A design value: most of the source within the inlier distance. Searched (down to 0.25)
  /// it let misses and a mirrored source through that a majority rule stops.
  double good_inliers = 0.5;
  double good_overlap = 0.5;  ///< A design value: the simulated pairs cannot calibrate it.
  double good_rmse_m = 0.4;
  double good_constraint = 1e-4;
  double good_margin = 0.1;
  double good_peak = 0.01;
  double failed_inliers = 0.2;
  double failed_overlap = 0.1;
};

/// What the verdict rests on; every figure is measured on the points the chain solved on
/// (after cropping and ground removal), except the overlap (the whole unified clouds).
struct Quality {
  Verdict verdict = Verdict::kFailed;
  std::vector<std::string> reasons;  ///< Why it is not good (empty for good).
  /// A pose was solved for; false when the pair was refused before solving (footprints apart).
  bool solved = false;
  double inlier_distance_m = 0;
  double overlap = 0;  ///< Share of the registered source footprint the target covers.
  double inliers_before = 0, inliers_after = 0;  ///< Shares within inlier_distance_m.
  double inlier_rmse_m = 0;                      ///< RMS distance of the inliers after.
  /// Smallest eigenvalue of the point-to-plane normal equations per pair (0..1, rotations at
  /// the pairs' radius): near 0, a direction is free (flat field, one roof, one façade).
  double constraint = 0;
  std::vector<double> eigenvalues;  ///< All six, smallest first (constraint is the first).
  std::string weakest;              ///< That direction in words.
  /// Share of the inliers lost when the pose moves 2 m along x or y or 3 degrees of yaw (the
  /// least of those six moves): near 0, the fit does not pin the pose (a flat field, a source
  /// matching only on its ground).
  double peak = 0;
  /// Share of the source the coarse winner explains minus that of the best distinct runner-up;
  /// NaN when the coarse stage did not run.
  double coarse_margin = std::numeric_limits<double>::quiet_NaN();
};

/// The verdict q's figures earn (not solved: failed).
Verdict VerdictOf(const Quality& q, const QualitySettings& settings);
/// Sets q.verdict and adds to q.reasons what keeps it from good.
void Judge(Quality& q, const QualitySettings& settings);

}  // namespace lprnet::pipeline
