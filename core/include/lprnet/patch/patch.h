// Patching and masking for the masked autoencoder (no torch): farthest point sampling,
// multi-scale FPS, KNN grouping into patches, hybrid random + block masking.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace lprnet::patch {

/// Points in float32, already centred and scaled (the network's frame).
using Points = std::vector<Eigen::Vector3f>;

/// Farthest point sampling of m indices starting at index `start`: the order depends only on
/// pairwise distances, so it is unchanged by a rigid motion of the points. Lowest index among
/// equals; from kGridFpsSamples samples on, a grid prunes the updates (the same result).
inline constexpr std::size_t kGridFpsSamples = 512;
std::vector<std::size_t> FarthestPointSample(const Points& points, std::size_t m,
                                             std::size_t start = 0);

/// Indices of the k nearest points (ascending distance) to each query.
std::vector<std::vector<std::size_t>> KNearest(const Points& points, const Points& queries,
                                               std::size_t k);

/// How patches are formed (Table V "KNN" vs "msFPS"; kBall: KNN cut at a radius, issue 12).
enum class Grouping { kKnn, kMsFps, kBall, kSoft };

/// Grouping settings.
struct GroupSettings {
  std::size_t input_points = 1024;  ///< Points of the block the network sees (FPS-chosen).
  std::size_t groups = 32;          ///< Patch centres (tokens).
  std::size_t group_size = 16;      ///< Points per patch.
  Grouping grouping = Grouping::kMsFps;
  std::size_t scales = 3;  ///< msFPS: FPS clouds of n, n/2, n/4 ... points.
  /// kBall: members are the nearest points within this radius (network units); the places of
  /// those beyond it repeat the nearest point, so a patch's extent no longer follows density.
  float ball_radius = 0.15f;
  float soft_radius = 2.5f;  ///< kSoft: patch radius in pool spacings.
  std::size_t levels = 1;    ///< kSoft: coarse-to-fine levels (SoftLevels).
};

/// Patches of one block: centres and member points relative to their centre.
struct PatchSet {
  std::size_t groups = 0, group_size = 0;
  std::vector<Eigen::Vector3f> centres;   ///< groups
  std::vector<Eigen::Vector3f> relative;  ///< groups * group_size, patch-major
  std::vector<uint8_t> scale;             ///< msFPS scale of each patch (0 = finest)
  /// Soft patches only: each member's weight, (1 - (d / radius)^2)^2 inside the radius and 0
  /// beyond; `relative` is then in units of the radius.
  std::vector<float> weight;
};

/// Groups a block. One FPS run orders the block's first input_points points; its first
/// `groups` points are the centres. With kKnn a patch is the k nearest raw points (its extent
/// follows the raw density). With kMsFps the FPS order is cut at n, n/2, n/4 ... (every scale is
/// a prefix of the one run) and patch i takes its k nearest points in the cloud of scale
/// i mod scales: extents follow the FPS spacing, not the raw density, and differ by scale.
PatchSet Group(const Points& block, const GroupSettings& settings);

/// Groups a block around given centres (anchored grouping, issue 12): the members of patch i are
/// chosen as in Group (kKnn: among the block's FPS sample; kMsFps: in the scale cloud i mod
/// scales) but around centres[i], and are stored relative to it without re-centring. Two
/// samplings compared around the same centres differ by a shift in every patch's content,
/// which self-centred patches hide (each view's own centres move with its sampling).
PatchSet GroupAround(const Points& block, const std::vector<Eigen::Vector3f>& centres,
                     const GroupSettings& settings);

/// Centres of an anchored comparison: the block's first `groups` FPS points (the same centres
/// Group picks).
std::vector<Eigen::Vector3f> FpsCentres(const Points& block, std::size_t groups);

/// One level of a soft comparison (issue 12): its member pool and patch radius.
struct SoftLevel {
  Points pool;
  float radius = 0;  ///< Network units.
};

/// Levels of a soft comparison, coarse to fine: FPS prefixes of input_points / 4^(levels-1-l)
/// points, each with radius radius_factor x its spacing (sqrt(xy area / points)). The radii
/// come from `reference`'s pools when given (both sides of a comparison must share them).
std::vector<SoftLevel> SoftLevels(const Points& block, std::size_t input_points, std::size_t levels,
                                  float radius_factor,
                                  const std::vector<SoftLevel>* reference = nullptr);

/// Soft patches around fixed centres: the group_size nearest pool points, weighted by their
/// distance so that a point entering or leaving the radius changes the feature continuously
/// (regrouping under a motion is then smooth, as Lucas-Kanade needs).
PatchSet SoftGroup(const Points& pool, const std::vector<Eigen::Vector3f>& centres,
                   std::size_t group_size, float radius);

/// Each soft patch's member weight: how much of the pool a token holds (its coverage).
std::vector<double> TokenWeights(const PatchSet& p);
/// The share of a reference token's weight a moving cloud must hold for the token to count: the
/// solver's default, which the lk trainer and the probe follow (docs/BENCHMARKS.md, issue 12).
inline constexpr double kMinCoverage = 0.45;
/// Whether a moving cloud's token covers the reference's: the reference holds points there and
/// the moving side at least `min_share` of their weight (the solver's and trainer's mask).
inline bool Covers(double moving, double reference, double min_share) {
  return reference > 0 && moving >= min_share * reference;
}
/// Per token (both weight lists from TokenWeights, same length), 1 where the moving cloud does
/// not cover the reference's token: the tokens the solve, the trainer and the probe leave out.
std::vector<uint8_t> Uncovered(const std::vector<double>& moving,
                               const std::vector<double>& reference, double min_share);
/// Per token, the weight of its residual in a solve step (IRLS): 0 where `uncovered`, else 1,
/// or, beyond `scale` times the median of the covered tokens' residual norms, that threshold
/// over its norm (Huber); scale 0: every covered token 1. The solver and the lk trainer alike.
std::vector<double> RobustTokenWeights(const std::vector<double>& residual_norms,
                                       const std::vector<uint8_t>& uncovered, double scale);
/// The solver's Huber scale, which the probe follows (docs/BENCHMARKS.md, issue 12).
inline constexpr double kRobustScale = 1.0;

/// The points moved by a rigid motion (4x4), for regrouping after the move.
Points Transformed(const Points& points, const Eigen::Matrix4f& motion);

/// Applies a rigid motion to grouped patches: centres move, relative points rotate. Equal to
/// regrouping the moved block (grouping is equivariant), without the cost.
PatchSet Move(const PatchSet& patches, const Eigen::Matrix3f& rotation,
              const Eigen::Vector3f& translation);

/// Masking settings: ratio of masked patches, of which block_share come from contiguous
/// regions (nearest centres to random seeds, at several region sizes) and the rest at random.
struct MaskSettings {
  double ratio = 0.6;
  double block_share = 0.5;
  std::size_t block_scales = 3;  ///< Region sizes cycle through 1/2, 1/4, 1/8 of the masked count.
};

/// True for masked patches; exactly round(ratio * groups) are masked. Seeded.
std::vector<bool> HybridMask(const PatchSet& patches, const MaskSettings& settings, uint64_t seed);

}  // namespace lprnet::patch
