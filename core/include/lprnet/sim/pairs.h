// Seeded pair simulators: the paper's protocol (noise, occlusion, rigid misalignment of a real
// LiDAR tile) and a heterogeneous one that turns a LiDAR tile into a photogrammetry-like source.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::sim {

/// Range of the random rigid misalignment: rotation about a random axis through the tile's
/// centroid, translation in a random direction.
struct Misalignment {
  double max_rotation_deg = 30.0;
  double max_translation_m = 2.0;
  /// > 0: the source is also scaled about the tile's centroid by 1 + u * this * 1e-6, u uniform
  /// in [-1, 1] (photogrammetry without ground control; issue 13).
  double max_scale_ppm = 0;
};

/// The paper's simulated protocol (Section IV.A.3).
struct PaperProtocol {
  double noise_sigma_m = 0.1;
  double min_occlusion = 0.2;
  double max_occlusion = 0.5;
  Misalignment misalignment;
};

/// A photogrammetry-like source made from a LiDAR tile.
struct HeteroProtocol {
  double top_cell_m = 1.0;  ///< Top surface: keep points near each cell's highest.
  double top_band_m = 0.5;
  double smooth_weight = 0.5;  ///< Blend of z with its 3x3-cell mean: rounds edges.
  double min_keep = 0.25;      ///< Density varies smoothly between min_keep and 1.
  double sigma_h_m = 0.05;     ///< Photogrammetry: horizontal noise smaller than vertical.
  double sigma_v_m = 0.15;
  int holes = 4;                    ///< Discs of missing reconstruction.
  double outlier_fraction = 0.005;  ///< Points lifted or dropped by 2-10 m.
  Misalignment misalignment;
};

/// A photogrammetric surface model as users have one (issue 12): new samples (never LiDAR
/// returns) of the visible top surface, heights blurred across edges, uneven density, holes,
/// height noise drawn per pair and gross outliers from 5 m below to 10 m above the scene.
struct SurfaceProtocol {
  double cell_m = 0.5;    ///< Top surface: the highest return per cell, gaps filled.
  int blur_cells = 1;     ///< Heights averaged over (2 b + 1)^2 cells: rounded edges.
  double density = 5.0;   ///< Points per m^2 where the density field is 1.
  double min_keep = 0.3;  ///< The density field varies smoothly between this and 1.
  double sigma_h_m = 0.05;
  double min_sigma_v_m = 0.10;  ///< Height noise, drawn per pair in [min, max].
  double max_sigma_v_m = 0.25;
  int holes = 4;
  double outlier_fraction = 0.01;
  Misalignment misalignment;
};

/// A simulated registration pair in the tile's own coordinates.
struct SimulatedPair {
  cloud::PointCloud source;
  cloud::PointCloud target;
  Eigen::Matrix4d gt = Eigen::Matrix4d::Identity();  ///< Maps source onto target.
  std::vector<std::size_t> source_index;  ///< Tile index each source point was made from.
  double occlusion = 0;                   ///< Fraction of points removed by occlusion / holes.
  double rotation_deg = 0;                ///< Of the applied misalignment.
  double translation_m = 0;
  double scale = 1;  ///< Applied to the source (gt undoes it).
};

/// Random misalignment pivoting about `pivot`: angle uniform in [0, max], axis uniform on the
/// sphere, translation uniform in [0, max] in a uniform direction.
Eigen::Matrix4d RandomMisalignment(uint64_t seed, const Eigen::Vector3d& pivot,
                                   const Misalignment& range, double* rotation_deg = nullptr,
                                   double* translation_m = nullptr);

/// The scale error of Misalignment::max_scale_ppm about `pivot` (identity when it is 0), from
/// a stream of its own so that pairs without one are the pairs they always were.
Eigen::Matrix4d RandomScaling(uint64_t seed, const Eigen::Vector3d& pivot, double max_scale_ppm,
                              double* scale = nullptr);

/// Paper protocol: target = the tile; source = noisy, occluded, misaligned copy.
SimulatedPair SimulatePaper(const cloud::PointCloud& tile, uint64_t seed,
                            const PaperProtocol& protocol = {});

/// Heterogeneous protocol: target = the tile; source = photogrammetry-like, misaligned.
SimulatedPair SimulateHetero(const cloud::PointCloud& tile, uint64_t seed,
                             const HeteroProtocol& protocol = {});

/// Surface protocol: target = the tile; source = its surface model, misaligned.
SimulatedPair SimulateSurface(const cloud::PointCloud& tile, uint64_t seed,
                              const SurfaceProtocol& protocol = {});

/// Pairs with no right answer, for calibrating and testing the quality verdict:
/// "unrelated" (`other`, another place, laid over the tile), "beyond-range" (the tile moved
/// farther than its own extent, both sides georeferenced), "flat" (a gently tilted field),
/// "roof" (one planar roof), "mirrored" (the tile mirrored in x). The source is a noisy,
/// misaligned copy as in the paper protocol; gt is the identity and means nothing.
const std::vector<std::string>& NegativeKinds();
SimulatedPair SimulateNegative(const std::string& kind, const cloud::PointCloud& tile,
                               const cloud::PointCloud& other, uint64_t seed);

/// Writes a 4x4 transform as four lines of row-major numbers that read back exactly.
void WriteTransform(const std::string& path, const Eigen::Matrix4d& transform);
/// Reads a rigid or similarity (one uniform scale) transform written by WriteTransform (16
/// numbers, rows first); throws on bad input.
Eigen::Matrix4d ReadTransform(const std::string& path);

}  // namespace lprnet::sim
