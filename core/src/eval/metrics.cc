#include "lprnet/eval/metrics.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "../common/centred_kdtree.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/transform.h"
#include "nn_tree.h"

namespace lprnet::eval {

NnStats NearestNeighbourRmse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             double cap) {
  if (source.empty() || target.empty()) return NnStats{};
  const detail::CentredKdTree tree(target);
  return NearestNeighbourRmse(source, target, tree, cap);
}

NnStats NearestNeighbourRmse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             const detail::CentredKdTree& tree, double cap) {
  NnStats s;
  if (source.empty() || target.empty()) return s;
  // Queries in parallel slices, then the distances gathered in point order: the same figures
  // as one thread's loop.
  std::vector<double> nearest(source.size(), std::numeric_limits<double>::infinity());
  const std::size_t slices = source.size() >= 100000 ? cloud::DefaultThreads() : 1;
  cloud::ParallelFor(slices, static_cast<unsigned>(slices), [&](std::size_t w) {
    const std::size_t first = source.size() * w / slices, last = source.size() * (w + 1) / slices;
    for (std::size_t i = first; i < last; ++i) {
      std::size_t index;
      float squared;
      if (!tree.NearestCentred(source.xyz[i] - tree.origin(), &index, &squared)) continue;
      // Recomputed in double from the original coordinates.
      nearest[i] = (source.xyz[i] - target.xyz[index]).norm();
    }
  });
  std::vector<double> distances;
  distances.reserve(source.size());
  for (double dist : nearest)
    if (dist <= cap) distances.push_back(dist);
  s.counted = distances.size();
  s.inlier_fraction = static_cast<double>(s.counted) / static_cast<double>(source.size());
  if (distances.empty()) return s;
  double sum = 0, sum_sq = 0;
  for (double d : distances) {
    sum += d;
    sum_sq += d * d;
  }
  s.rmse = std::sqrt(sum_sq / distances.size());
  s.mean = sum / distances.size();
  auto mid = distances.begin() + distances.size() / 2;
  std::nth_element(distances.begin(), mid, distances.end());
  s.median = *mid;
  return s;
}

DsmGrid CommonFrame(const cloud::PointCloud& a, const cloud::PointCloud& b, double cell) {
  if (!(cell > 0)) throw std::invalid_argument("DSM cell size must be positive");
  cloud::Bounds box = a.ComputeBounds();
  const cloud::Bounds bb = b.ComputeBounds();
  if (!bb.Empty()) {
    box.Extend(bb.min);
    box.Extend(bb.max);
  }
  if (box.Empty()) {
    DsmGrid g;
    g.cell = cell;
    return g;
  }
  // 25 M cells (200 MB a grid; the difference needs three): a 5 km block at 1 m.
  return cloud::GridFrame(std::floor(box.min.x() / cell) * cell,
                          std::floor(box.min.y() / cell) * cell, box.max.x(), box.max.y(), cell,
                          2.5e7);
}

DsmGrid RasterizeMaxZ(const cloud::PointCloud& c, const DsmGrid& frame) {
  DsmGrid g = frame;
  cloud::RasterizeMaxZ(c.xyz, &g);
  return g;
}

DsmGrid RasterizeMeanZ(const cloud::PointCloud& c, const DsmGrid& frame) {
  DsmGrid g = frame;
  const std::size_t cells = static_cast<std::size_t>(g.width) * static_cast<std::size_t>(g.height);
  std::vector<double> sum(cells, 0.0);
  std::vector<uint32_t> count(cells, 0);
  for (const auto& p : c.xyz) {
    const double fi = std::floor((p.x() - g.x0) / g.cell);
    const double fj = std::floor((p.y() - g.y0) / g.cell);
    if (!(fi >= 0 && fj >= 0 && fi < g.width && fj < g.height)) continue;
    const std::size_t k = static_cast<std::size_t>(fj) * static_cast<std::size_t>(g.width) +
                          static_cast<std::size_t>(fi);
    sum[k] += p.z();
    ++count[k];
  }
  g.z.assign(cells, std::nan(""));
  for (std::size_t k = 0; k < cells; ++k)
    if (count[k] > 0) g.z[k] = sum[k] / count[k];
  return g;
}

double DsmDifference(const cloud::PointCloud& a, const cloud::PointCloud& b, double cell,
                     DsmGrid* difference, std::size_t* common_cells, DsmCells a_cells) {
  const DsmGrid frame = CommonFrame(a, b, cell);
  const DsmGrid ga =
      a_cells == DsmCells::kMean ? RasterizeMeanZ(a, frame) : RasterizeMaxZ(a, frame);
  const DsmGrid gb = RasterizeMaxZ(b, frame);
  DsmGrid diff = frame;
  diff.z.assign(ga.z.size(), std::nan(""));
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < ga.z.size(); ++k) {
    if (std::isnan(ga.z[k]) || std::isnan(gb.z[k])) continue;
    diff.z[k] = ga.z[k] - gb.z[k];
    sum += std::abs(diff.z[k]);
    ++n;
  }
  if (difference) *difference = std::move(diff);
  if (common_cells) *common_cells = n;
  return n ? sum / static_cast<double>(n) : std::nan("");
}

Eigen::Matrix4d AboutPivot(const Eigen::Matrix4d& t, const Eigen::Vector3d& pivot) {
  Eigen::Matrix4d to = Eigen::Matrix4d::Identity(), from = Eigen::Matrix4d::Identity();
  to.topRightCorner<3, 1>() = -pivot;
  from.topRightCorner<3, 1>() = pivot;
  return to * t * from;
}

double RotationErrorDeg(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth) {
  // Similarity transforms: each 3x3 part divided by its uniform scale first.
  auto rotation = [](const Eigen::Matrix4d& m) {
    const Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
    return Eigen::Matrix3d(a / std::cbrt(a.determinant()));
  };
  const Eigen::Matrix3d r = rotation(estimate).transpose() * rotation(truth);
  const double c = std::clamp((r.trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

double ScaleOf(const Eigen::Matrix4d& transform) {
  return std::cbrt(transform.topLeftCorner<3, 3>().determinant());
}

double TranslationErrorM(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth,
                         const Eigen::Vector3d& pivot) {
  const Eigen::Vector4d p(pivot.x(), pivot.y(), pivot.z(), 1.0);
  return (estimate * p - truth * p).head<3>().norm();
}

double RmseT(const std::vector<Eigen::Matrix4d>& estimates,
             const std::vector<Eigen::Matrix4d>& truths,
             const std::vector<Eigen::Vector3d>& pivots) {
  if (estimates.size() != truths.size() || estimates.size() != pivots.size() || estimates.empty()) {
    throw std::invalid_argument("RmseT needs equally many estimates, truths and pivots (> 0)");
  }
  double sum = 0;
  for (std::size_t i = 0; i < estimates.size(); ++i) {
    sum += (AboutPivot(estimates[i], pivots[i]) - AboutPivot(truths[i], pivots[i])).norm();
  }
  return std::sqrt(sum / static_cast<double>(estimates.size()));
}

bool Success(double rre_deg, double rte_m, bool strict) {
  return strict ? (rre_deg < 1.0 && rte_m < 0.1) : (rre_deg < 5.0 && rte_m < 0.3);
}

}  // namespace lprnet::eval
