// Coarse initialisation for large offsets in aerial data: level the source (its dominant
// surface normal onto the target's), then search yaw exhaustively and the horizontal shift by
// FFT cross-correlation of 2.5D height-above-local-minimum rasters, then the height offset by
// the median raster difference. Reaches hundreds of metres and any yaw; ICP refines after.
#pragma once

#include <atomic>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::solve {

/// Search settings (metres, degrees).
struct CoarseSettings {
  double cell_m = 2.0;         ///< Raster cell of the yaw / shift search.
  double yaw_range_deg = 180;  ///< Yaws searched: -range..+range.
  double yaw_step_deg = 2.0;
  double window_m = 24.0;  ///< Local-minimum window: heights above it cancel terrain and
                           ///< vertical offsets, leaving buildings and trees.
  bool level = true;       ///< Align the dominant normals first (tilted sources).
  int candidates = 6;      ///< Yaw peaks returned (best first), for a caller to verify.
  /// When it becomes true the yaw sweep stops early (the caller then abandons the result).
  const std::atomic<bool>* cancel = nullptr;
};

/// One local maximum of the correlation over yaw, with its shift and height.
struct CoarseCandidate {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Source -> target.
  double yaw_deg = 0;
  double score = 0;
};

/// Outcome of the coarse search.
struct CoarseResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Source -> target.
  double yaw_deg = 0;                                       ///< Of the best match.
  double tilt_deg = 0;                                      ///< Levelling rotation applied first.
  double score = 0;                         ///< Normalised correlation of the best match (0..1).
  double runner_up = 0;                     ///< Best score at least 20 deg of yaw away (ambiguity).
  std::vector<CoarseCandidate> candidates;  ///< Yaw peaks, best first (the first is `transform`).
};

/// Both clouds in metres, any magnitude (centred inside); needs a few thousand points each.
CoarseResult CoarseAlign(const cloud::PointCloud& source, const cloud::PointCloud& target,
                         const CoarseSettings& settings = {});

}  // namespace lprnet::solve
