// register(source, target): the whole chain of the paper, tile-wise — CRS unification, crop to
// the overlap, CSF ground removal, per-tile feature-metric IC-LK, robust combination of the
// tiles, optional ICP refinement — and the fused output.
#pragma once

#include <atomic>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/model/model.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/solve/baselines.h"
#include "lprnet/solve/coarse.h"
#include "lprnet/solve/iclk.h"
#include "lprnet/solve/icp.h"

namespace lprnet::pipeline {

/// Every stage's switches, with the defaults the CLI uses.
struct RegisterSettings {
  preprocess::UnifySettings unify;
  /// Coarse stage for large offsets (before cropping): "auto" searches and then picks the start
  /// as `coarse_verify` says; "height" always keeps the best correlation peak; "off" skips it.
  std::string coarse = "auto";
  /// "lprnet" (tiles, learned solve, guard, ICP) or a baseline of solve/baselines.h, which then
  /// replaces the learned solve and ICP (fpfh-ransac is followed by ICP).
  std::string method = "lprnet";
  solve::BaselineSettings baseline;
  solve::CoarseSettings coarse_settings;
  bool crop_to_overlap = true;
  preprocess::OverlapSettings overlap{5.0, 2};
  bool remove_ground = true;  ///< As in the paper: ground is removed before solving.
  preprocess::CsfSettings csf;
  double tile_size_m = 60.0;
  /// The paper's learned tile solve (IC-LK on the network's feature) before ICP. Off by
  /// default: on 120 simulated pairs from real LiDAR it adds nothing to coarse + ICP
  /// (docs/BENCHMARKS.md); the embedded model serves it when asked.
  bool learned = false;
  solve::IclkSettings iclk;
  double consensus_deg = 2.0;  ///< Tiles agreeing within these bounds support each other.
  double consensus_m = 1.0;
  bool refine = true;
  /// After ICP on the non-ground points, repeat its fine gates with the ground: heterogeneous
  /// pairs 33 % -> 72 % strict (docs/BENCHMARKS.md).
  bool refine_with_ground = true;
  /// After ICP, a horizontal shift from 0.25 m height rasters, then the fine ICP gates again.
  /// It rescued point-to-point ICP stuck a scan line off; with point-to-plane ICP it costs
  /// (hetero 93 % / 100 % -> 92 % / 95 %, docs/BENCHMARKS.md), so it is off by default.
  bool height_shift = false;
  double height_reach_m = 2.5;  ///< Shifts searched: +-this.
  int height_shift_rounds = 3;  ///< Shift + ICP repeated while a shift is found.
  /// "auto": the delivered pose and the coarse candidates are each refined by a quick ICP and
  /// the one that explains most of the source wins; false: the best correlation peak, kept
  /// when it raises the share within 1 m by 0.1.
  bool coarse_verify = true;
  /// Below this correlation score the coarse stage also tries yaws of +-10..30 deg about the
  /// delivered pose (flat or wooded tiles correlate weakly).
  double coarse_confident = 0.5;
  solve::IcpSettings icp;
  /// Checked between stages and tiles; when it becomes true, Register throws Cancelled.
  const std::atomic<bool>* cancel = nullptr;
};

/// Thrown when RegisterSettings::cancel was raised (a client went away, a deadline passed).
struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("registration cancelled") {}
};

/// One tile's solve.
struct TileResult {
  preprocess::TileRect rect;
  std::size_t source_points = 0, target_points = 0;
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Unified frame, metres.
  int iterations = 0;
  bool converged = false;
  double mismatch_initial = 0, mismatch_final = 0;
  bool inlier = false;  ///< Part of the consensus.
};

/// Outcome of a registration.
struct RegisterResult {
  /// Source -> target in the files' coordinates (the source's after reprojection into the
  /// target's CRS when they differed; see `reprojected`).
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d transform_unrefined = Eigen::Matrix4d::Identity();  ///< Where ICP started.
  Eigen::Matrix4d transform_learned = Eigen::Matrix4d::Identity();  ///< Tile consensus, unguarded.
  bool converged = false;
  int iterations = 0;  ///< IC-LK iterations summed over tiles, plus ICP's.
  double rmse = 0;     ///< NN-RMSE (capped at 1 m) of the registered source, metres.
  double rmse_initial = 0;
  double rmse_unrefined = 0;  ///< Of the tile consensus (transform_learned).
  bool reprojected = false;
  std::string method = "lprnet";  ///< What solved it.
  /// A coarse candidate (not the delivered pose) won the verification and moved the source.
  bool coarse_applied = false;
  /// The coarse stage's transform: the verified start after its quick ICP.
  Eigen::Matrix4d transform_coarse = Eigen::Matrix4d::Identity();
  double coarse_score = 0;    ///< Its correlation (0..1).
  double height_shift_m = 0;  ///< Shift the height-raster step moved ICP's result by.
  /// The learned consensus was used (a majority of tiles agreed and it lowered the NN-RMSE of
  /// the solved points); otherwise refinement starts from the identity.
  bool learned_accepted = false;
  std::size_t ground_source = 0, ground_target = 0;
  bool ground_kept = false;  ///< Ground removal would have left too few points; it was skipped.
  std::vector<TileResult> tiles;
  double ms = 0;
  std::vector<std::pair<std::string, double>> stage_ms;
};

/// Robust consensus of per-tile transforms (centres: where each tile's points are); marks the
/// tiles that support it as inliers.
Eigen::Matrix4d CombineTiles(std::vector<TileResult>& tiles,
                             const std::vector<Eigen::Vector3d>& centres, double max_deg,
                             double max_m);

/// Runs the chain. The clouds are taken in their own CRS and units.
RegisterResult Register(const cloud::PointCloud& source, const cloud::PointCloud& target,
                        const model::Model& model, const RegisterSettings& settings = {});

/// The fused cloud: the registered source and the target (their ground included), in the
/// target's CRS, with the attributes both carry.
cloud::PointCloud Fuse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                       const Eigen::Matrix4d& transform, const RegisterSettings& settings = {});

}  // namespace lprnet::pipeline
