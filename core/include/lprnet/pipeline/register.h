// register(source, target): the chain, stage by stage — unify CRS and units, coarse search
// (+ verification), crop to the overlap, CSF ground removal, the learned tile solve (optional),
// ICP refinement (then its fine gates with the ground) — and the fused output. Torch-free: the
// learned stage is a solve::LearnedSolver the caller passes.
#pragma once

#include <atomic>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/pipeline/quality.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/solve/baselines.h"
#include "lprnet/solve/coarse.h"
#include "lprnet/solve/icp.h"
#include "lprnet/solve/learned.h"
#include "lprnet/solve/surface.h"

namespace lprnet::pipeline {

/// What solves the pair after preprocessing. kLprnet is the chain (coarse, optional learned
/// stage, ICP); kFmr / kPointNetLk are the paper's learned chain run with a shared-MLP model;
/// the rest are the classical baselines of solve/baselines.h on the same preprocessed clouds.
enum class Method {
  kLprnet,
  kFmr,
  kPointNetLk,
  kIcp,
  kIcpPlane,
  kGicp,
  kNdt,
  kFpfhRansac,
  kRobustIcp
};
/// The coarse stage: kAuto searches and verifies the start, kOff keeps the delivered pose,
/// kFallback keeps it and searches only when the result's verdict is not good (then the better
/// of the two results is delivered: the learned chain with the classical one behind it).
enum class CoarseMode { kAuto, kOff, kFallback };
/// Matching heights against the target's DSM after ICP (solve/surface.h): kAuto does it when
/// the source looks like a surface model (LooksLikeSurfaceModel).
enum class SurfaceMatch { kAuto, kOn, kOff };
/// What the solved transform may do: move and turn (kRigid), or also scale uniformly
/// (kSimilarity: photogrammetry without ground control; ICP solves the scale, issue 13).
enum class TransformKind { kRigid, kSimilarity };

/// Names on the command line and the wire ("lprnet", "icp-plane", "auto", "plane" ...); the
/// parsers throw std::invalid_argument listing the accepted names.
Method ParseMethod(const std::string& name);
const char* MethodName(Method method);
CoarseMode ParseCoarseMode(const std::string& name);
const char* CoarseModeName(CoarseMode mode);
solve::IcpMetric ParseIcpMetric(const std::string& name);
const char* IcpMetricName(solve::IcpMetric metric);
SurfaceMatch ParseSurfaceMatch(const std::string& name);
const char* SurfaceMatchName(SurfaceMatch mode);
TransformKind ParseTransformKind(const std::string& name);
/// A source without LiDAR's signature: no intensity and no point with several returns
/// (photogrammetric clouds carry colour, not returns; attributes that are absent count as such).
bool LooksLikeSurfaceModel(const cloud::PointCloud& source);
/// The method runs the learned solve (and so needs a LearnedSolver).
bool IsLearnedVariant(Method method);

/// How the coarse stage picks its start: the delivered pose, each correlation peak and, when the
/// correlation is weak, extra yaws about the delivered pose, each refined by a quick ICP; the
/// refined pose that puts most of the source within `within_m` wins (the delivered pose on ties).
struct VerifySettings {
  double voxel_m = 1.0;  ///< Both clouds are voxelled to this for the search and verification.
  std::vector<double> gates_m = {8.0, 4.0, 2.0, 1.0};  ///< The quick ICP's gates.
  std::size_t max_points = 5000;
  int patience = 3;  ///< A ranking, not the final pose: stop once it stops improving.
  double within_m = 0.5;
  /// Below this correlation score (flat or wooded tiles correlate weakly) the extra yaws are tried.
  double confident = 0.5;
  std::vector<double> extra_yaws_deg = {-30, -20, -10, 10, 20, 30};
  /// The quick ICP: the chain's ICP settings with this stage's gates, points and patience.
  solve::IcpSettings Quick(const solve::IcpSettings& icp) const;
};

/// Every stage's switches, with the defaults the CLI uses.
/// The chain's CSF: the published settings, with the cloth coarsened beyond 125 000 particles
/// (a block of ~175 m at 0.5 m) up to 2 m (a 700 m block). A cloth's cost is its particles
/// times its iterations, which grow as it refines (500 m: 2.1 -> 0.35 s, the pose unchanged);
/// beyond 700 m the cloth stays at 2 m and its cost grows with the area (docs/BENCHMARKS.md).
inline preprocess::CsfSettings ChainCsf() {
  preprocess::CsfSettings c;
  c.max_particles = 125000;
  c.coarsest_resolution = 2.0;
  return c;
}

struct RegisterSettings {
  Method method = Method::kLprnet;
  /// The paper's learned tile solve before ICP (kLprnet). Off by default: on the benchmark
  /// pairs it adds nothing to coarse + ICP (docs/BENCHMARKS.md).
  bool learned = false;
  preprocess::UnifySettings unify;
  preprocess::CoordinateLimits limits;  ///< Checked after unification.
  CoarseMode coarse = CoarseMode::kAuto;
  solve::CoarseSettings coarse_settings;
  VerifySettings verify;
  bool crop_to_overlap = true;
  preprocess::OverlapSettings overlap{5.0, 2};
  /// > 0: the target is reduced to its upper surface (highest point per cell of this size)
  /// before solving, for surface-model sources (photogrammetry) against multi-return LiDAR.
  double target_surface_m = 0;
  bool remove_ground = true;  ///< As in the paper: ground is removed before solving.
  preprocess::CsfSettings csf = ChainCsf();
  /// Ground removal is skipped (and reported) when it would leave fewer points than this on a
  /// side: mostly-ground areas (fields, car parks) are solved on their ground instead.
  std::size_t min_points_without_ground = 128;
  /// Fewer points than this on a side after cropping and ground removal is an error.
  std::size_t min_points = 32;
  /// The learned solve compares the clouds with their ground (CSF's split is for ICP): ground
  /// removal cuts a photogrammetric surface and multi-return LiDAR differently, and the paper's
  /// non-ground-only solve lost on every protocol (docs/BENCHMARKS.md, issue 12).
  bool learned_with_ground = true;
  /// > 0: for surface-model sources (LooksLikeSurfaceModel) the learned solve compares them
  /// with the target's upper surface (highest point per cell of this size), like with like;
  /// ICP keeps the whole target. 0: off.
  double learned_target_surface_m = 0.5;
  double tile_size_m = 60.0;  ///< Tiles of the learned solve.
  solve::IclkSettings iclk;
  double consensus_deg = 2.0;  ///< Tiles agreeing within these bounds support each other.
  double consensus_m = 1.0;
  bool refine = true;
  TransformKind transform = TransformKind::kRigid;
  /// After ICP on the non-ground points, repeat its fine gates with the ground: shared terrain
  /// pins the height and tilt of surface-model sources.
  bool refine_with_ground = true;
  std::vector<double> ground_gates_m = {1.0, 0.5, 0.3};
  solve::IcpSettings icp;
  /// After ICP, match the source's heights against the target's DSM (kAuto: for surface-model
  /// sources). Point-to-plane ICP pulls a blurred surface model sideways; heights do not.
  SurfaceMatch surface_match = SurfaceMatch::kAuto;
  solve::SurfaceMatchSettings surface;
  solve::BaselineSettings baseline;
  QualitySettings quality;
  /// Georeferenced clouds (both with a CRS) whose footprints lie farther apart than their own
  /// extent are refused before solving (verdict failed): no search reaches that far.
  bool refuse_distant_footprints = true;
  /// Checked between and inside stages; when it becomes true, Register throws Cancelled.
  const std::atomic<bool>* cancel = nullptr;
};

/// Thrown when RegisterSettings::cancel was raised (a client went away, a deadline passed).
struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("registration cancelled") {}
};

/// One tile's learned solve.
struct TileResult {
  preprocess::TileRect rect;
  std::size_t source_points = 0, target_points = 0;
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Unified frame, metres.
  int iterations = 0;
  bool converged = false;
  double mismatch_initial = 0, mismatch_final = 0;
  bool inlier = false;  ///< Part of the consensus.
};

/// Outcome of a registration. Transforms map source to target in the files' coordinates (the
/// source's after reprojection into the target's CRS when they differed; see `reprojected`).
struct RegisterResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  /// The transform's uniform scale, cbrt(det) of its 3x3 part: 1 for rigid ones.
  double scale = 1;
  Eigen::Matrix4d transform_unrefined = Eigen::Matrix4d::Identity();  ///< Where ICP started.
  Eigen::Matrix4d transform_learned = Eigen::Matrix4d::Identity();  ///< Tile consensus, unguarded.
  Eigen::Matrix4d transform_coarse = Eigen::Matrix4d::Identity();   ///< The verified start.
  /// The stage that delivered the transform stopped because it settled: the surface matching
  /// when it ran, else the final ICP run (or the baseline's own test; without refinement, the
  /// consensus tiles' IC-LK).
  bool converged = false;
  /// Iterations run: IC-LK summed over tiles, the baseline's, and every ICP run of the chain
  /// after the coarse stage (the verification's quick ICPs are not counted).
  int iterations = 0;
  /// NN-RMSE (1 m cap, metres) of the points the chain solved on (after cropping and ground
  /// removal; every k-th, k = n / 250 000, of more) against the target's: at the delivered pose,
  /// where ICP started, and registered; NaN when no point was within the cap.
  double rmse_initial = 0;
  double rmse_unrefined = 0;
  double rmse = 0;
  /// Share of those source points within 1 m of the target: delivered and registered.
  double inliers_initial = 0;
  double inliers = 0;
  bool reprojected = false;
  Method method = Method::kLprnet;
  bool coarse_applied = false;    ///< A coarse candidate (not the delivered pose) won.
  double coarse_score = 0;        ///< Correlation of the best peak (0..1).
  double coarse_share = 0;        ///< Share of the source within verify.within_m of the winner.
  bool coarse_converged = false;  ///< The winner's quick ICP settled (not on its cap).
  /// The learned consensus was used (a majority of tiles agreed, it lowered the solved points'
  /// NN cost with every point counted, those beyond 1 m at 1 m, and, refined, it explained no
  /// less of the source than the coarse pose refined); otherwise the result is refined from
  /// the coarse stage's pose.
  bool learned_accepted = false;
  /// CoarseMode::kFallback: the first result was not good, so the coarse search ran too.
  bool coarse_searched = false;
  std::size_t ground_source = 0, ground_target = 0;
  bool ground_kept = false;      ///< Ground removal would have left too few points; it was skipped.
  bool surface_matched = false;  ///< Heights were matched against the target's DSM after ICP.
  std::vector<TileResult> tiles;
  Quality quality;  ///< The verdict; when !quality.solved the figures above were not measured.
  double ms = 0;
  std::vector<std::pair<std::string, double>> stage_ms;  ///< In the order the stages ran.
};

/// Robust consensus of per-tile transforms (centres: where each tile's points are); marks the
/// tiles that support it as inliers.
Eigen::Matrix4d CombineTiles(std::vector<TileResult>& tiles,
                             const std::vector<Eigen::Vector3d>& centres, double max_deg,
                             double max_m);

/// Runs the chain on clouds in their own CRS and units. `learned` is needed (and used) only by
/// the learned stage (settings.learned, kFmr, kPointNetLk); throws std::invalid_argument on bad
/// settings, too few points or a learned stage without a solver.
RegisterResult Register(const cloud::PointCloud& source, const cloud::PointCloud& target,
                        const RegisterSettings& settings = {},
                        const solve::LearnedSolver* learned = nullptr);

/// The source in the target's CRS (reprojected when they differ), the frame transforms are
/// defined in; throws std::invalid_argument when one side has no CRS and settings.unify.force
/// is false.
cloud::PointCloud SourceInTargetCrs(const cloud::PointCloud& source,
                                    const cloud::PointCloud& target,
                                    const RegisterSettings& settings = {});

/// The target with the already registered source appended, in the target's CRS.
cloud::PointCloud FuseMoved(const cloud::PointCloud& moved, const cloud::PointCloud& target);

/// The fused cloud: the registered source and the target (their ground included), in the
/// target's CRS, with the attributes both carry.
cloud::PointCloud Fuse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                       const Eigen::Matrix4d& transform, const RegisterSettings& settings = {});

}  // namespace lprnet::pipeline
