// The learned feature-metric solve (the paper's network + IC-LK, Eqs. 6-11) behind a narrow,
// torch-free interface: the classical chain and its callers never link or load libtorch, and
// a caller that wants the learned stage hands Register a solver built from a model.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/patch/patch.h"

namespace lprnet::solve {

/// IC-LK settings; steps and sizes are in the network frame (metres / scale_m) unless named _m.
/// Soft models' finite-difference step in patch radii (the solver's and the lk trainer's).
inline constexpr double kSoftJacobianStepRadii = 0.1;

struct IclkSettings {
  int max_iterations = 30;
  double min_update = 1e-4;     ///< Stop when the accepted twist is shorter than this.
  double jacobian_step = 0.02;  ///< Finite-difference twist (rad, network units), Eq. 10.
  double damping = 1e-2;        ///< Levenberg-Marquardt: lambda = damping * trace(J^T J) / 6.
  double max_step = 0.5;        ///< Twists are clamped to this length.
  int backtrack = 4;  ///< Halvings tried when a step does not lower the mismatch (one level).
  /// Soft models with levels: halvings at the finest level and at each coarser one. Their
  /// training unrolls plain full steps and a coarse level's minimum is only the next level's
  /// start: with one halving at the finest and none above, a 60 m tile's solve costs a fifth
  /// to a quarter less with the same figures on 60 pairs per protocol (docs/BENCHMARKS.md).
  int fine_backtrack = 1;
  int coarse_backtrack = 0;
  /// Soft models: tokens whose source side holds less than this share of the target side's
  /// member weight are left out of the solve (occlusion, holes); 0 keeps every token.
  /// Measured with models/lk/1 on 60 paper pairs from 30 deg / 2 m: 0.45 gives 90 % loose,
  /// 52 % strict; 0.3: 90 %, 48 % (docs/BENCHMARKS.md). mask_uncovered models also keep those
  /// tokens out of attention (chosen at each level's start).
  double min_coverage = patch::kMinCoverage;
  /// Soft models: the covered tokens' residuals reweighted at every step (IRLS, Huber weights,
  /// patch::RobustTokenWeights: a token beyond this many times the median covered token's
  /// residual norm weighs the threshold over its norm), so changed, sparse or half-seen patches
  /// count less than one pooled least-squares fit lets them; 0: least squares. From 30 deg / 2 m
  /// with models/default/4, 60 pairs: hetero 53 -> 68 % strict, paper 90 -> 93 %, the held-out
  /// brighton cloud 50 -> 57 % (docs/BENCHMARKS.md).
  double robust_scale = patch::kRobustScale;
  /// Soft models with levels: how many of them to solve, the finest last (0: the model's
  /// ModelConfig::solve_levels, whose 0 is all). Models
  /// trained through the solver (lk objective) widen their basin coarse to fine: from 30 deg /
  /// 2 m, 85 % loose with all three levels against 25 % with the finest (20 paper pairs,
  /// docs/BENCHMARKS.md).
  int levels = 0;
  /// Soft models: threads for a step's independent passes (the Jacobian's perturbations, the
  /// step's halvings), one OpenMP thread each; 0: the solver's choice (its cores for a lone
  /// tile, one per tile when tiles run side by side).
  unsigned threads = 0;
  int subsamples = 1;  ///< > 1: features averaged over random subsamples (own centres).
  uint64_t seed = 1;   ///< Of the subsamples.
};

/// Outcome; transform maps source coordinates onto target coordinates (the clouds' own frame).
struct IclkResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  int iterations = 0;
  bool converged = false;  ///< Stopped on a small update or when no step helped.
  /// ||F(source) - F(target)|| / ||F(target)|| at the start; with coverage masking (soft
  /// models) the difference counts the tokens compared at that step only, each with its
  /// robust weight (the cost the step lowers).
  double mismatch_initial = 0;
  double mismatch_final = 0;
  /// After every accepted step: never increasing within a level, except where the coverage
  /// mask, recomputed at each step, admits or drops tokens.
  std::vector<double> mismatch;
};

/// One tile of a tiled solve: the clouds it compares.
struct TilePair {
  cloud::PointCloud source, target;
};
/// Makes tile i when a thread takes it, so that only the tiles in flight are held.
using TileMaker = std::function<TilePair(std::size_t)>;

/// A learned solver with its weights resident; thread-safe for concurrent Solve calls.
class LearnedSolver {
 public:
  virtual ~LearnedSolver() = default;
  /// Fewest points a tile must hold for the network to see a full block (its input size).
  virtual std::size_t MinTilePoints() const = 0;
  /// Fewest points a cloud must hold to be grouped at all (the network's patch count).
  virtual std::size_t MinPoints() const = 0;
  /// IC-LK from `initial` (source -> target); throws std::invalid_argument on too few points.
  virtual IclkResult Solve(const cloud::PointCloud& source, const cloud::PointCloud& target,
                           const Eigen::Matrix4d& initial, const IclkSettings& settings) const = 0;
  /// Solves `count` tiles from identity on up to `threads` threads, results in the tiles'
  /// order; `check` runs before each tile (it throws to stop). The default calls Solve on each.
  virtual std::vector<IclkResult> SolveTiles(std::size_t count, const TileMaker& make,
                                             const IclkSettings& settings, unsigned threads,
                                             const std::function<void()>& check = {}) const;
};

}  // namespace lprnet::solve
