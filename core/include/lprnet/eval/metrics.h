// Registration metrics of the paper (Section IV.B): nearest-neighbour RMSE (Eq. 12), DSM
// elevation difference, RMSE-T (Eq. 13), plus RRE / RTE and success rates. Inputs in metres.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/cloud/raster.h"

namespace lprnet::eval {

/// Nearest-neighbour distances from every source point to the target.
struct NnStats {
  double rmse = 0;  ///< Eq. 12 over the points counted.
  double mean = 0;
  double median = 0;
  std::size_t counted = 0;     ///< Points within the cap.
  double inlier_fraction = 0;  ///< counted / source size.
};

/// Eq. 12; with a finite cap, source points farther than cap from the target are left out
/// (partial overlap) and inlier_fraction says how many were kept.
NnStats NearestNeighbourRmse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             double cap = std::numeric_limits<double>::infinity());

/// A max-z raster: the highest point per cell (NaN where a cell is empty).
using DsmGrid = cloud::MaxZGrid;

/// Max-z grid of a cloud over a given frame (x0, y0, cell, width, height from `frame`).
DsmGrid RasterizeMaxZ(const cloud::PointCloud& cloud, const DsmGrid& frame);

/// A frame covering both clouds at the given cell size.
DsmGrid CommonFrame(const cloud::PointCloud& a, const cloud::PointCloud& b, double cell);

/// How a DSM cell's height is taken from a cloud's points: the highest (LiDAR: the top of
/// every return), or their mean (a surface model, whose samples all lie on the surface: the
/// highest of n samples with noise sigma sits ~1.4 sigma high at n = 8).
enum class DsmCells { kHighest, kMean };

/// Mean-z grid of a cloud over a given frame (NaN where a cell is empty).
DsmGrid RasterizeMeanZ(const cloud::PointCloud& cloud, const DsmGrid& frame);

/// DSM difference: mean |z_a - z_b| over the cells both clouds cover; `difference` (optional)
/// receives the signed a - b grid (NaN elsewhere). Returns NaN when no cell is shared. `a_cells`
/// says how a's cells are taken; b's are always the highest point.
double DsmDifference(const cloud::PointCloud& a, const cloud::PointCloud& b, double cell,
                     DsmGrid* difference = nullptr, std::size_t* common_cells = nullptr,
                     DsmCells a_cells = DsmCells::kHighest);

/// Expresses a transform about a pivot: T' = Tr(-p) T Tr(p). Georeferenced transforms carry
/// translations of rotation x coordinates (kilometres for a small angle), so errors are compared
/// about the data's centroid.
Eigen::Matrix4d AboutPivot(const Eigen::Matrix4d& transform, const Eigen::Vector3d& pivot);

/// Relative rotation error in degrees: angle of R_est^T R_gt (scales divided out first).
double RotationErrorDeg(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth);

/// Uniform scale of a (similarity) transform: cbrt of its 3x3 part's determinant.
double ScaleOf(const Eigen::Matrix4d& transform);

/// Relative translation error in metres at the pivot: |est(p) - truth(p)|.
double TranslationErrorM(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth,
                         const Eigen::Vector3d& pivot);

/// Eq. 13 exactly: sqrt( mean_i ||T_est,i - T_gt,i||_F ) over pairs (each about its pivot).
double RmseT(const std::vector<Eigen::Matrix4d>& estimates,
             const std::vector<Eigen::Matrix4d>& truths,
             const std::vector<Eigen::Vector3d>& pivots);

/// Success thresholds: strict (1 deg, 0.1 m) and loose (5 deg, 0.3 m).
bool Success(double rre_deg, double rte_m, bool strict);

/// Writes an 8-bit RGB image (row-major, top row first) as PNG, atomically.
void WriteRgbPng(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb);

/// Writes a PNG heat map of one or more signed DSM difference grids side by side (blue below,
/// red above, white at zero, clipped at +-clip_m; grey where undefined), e.g. before | after.
void WriteDsmDifferencePng(const std::string& path, const std::vector<DsmGrid>& panels,
                           double clip_m = 2.0);

}  // namespace lprnet::eval
