#include "lprnet/solve/surface.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "lprnet/cloud/large_buffer.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/raster.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/solve/se3.h"

namespace lprnet::solve {
namespace {

// Fills empty cells from their filled neighbours (a few passes: gaps between LiDAR strips, not
// whole missing areas), then smooths with 3 x 3 means; NaN stays where nothing is near.
void FillAndSmooth(cloud::MaxZGrid& g, int fill_passes, int smooth_passes) {
  const int w = g.width, h = g.height;
  auto pass = [&](bool only_empty) {
    std::vector<double> out = g.z;
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        const double here = g.z[static_cast<std::size_t>(r) * w + c];
        if (only_empty != std::isnan(here)) continue;
        double sum = 0;
        int n = 0;
        for (int dr = -1; dr <= 1; ++dr) {
          for (int dc = -1; dc <= 1; ++dc) {
            const int rr = r + dr, cc = c + dc;
            if (rr < 0 || rr >= h || cc < 0 || cc >= w) continue;
            const double v = g.z[static_cast<std::size_t>(rr) * w + cc];
            if (!std::isnan(v)) sum += v, ++n;
          }
        }
        if (n > 0) out[static_cast<std::size_t>(r) * w + c] = sum / n;
      }
    }
    g.z.swap(out);
  };
  for (int i = 0; i < fill_passes; ++i) pass(true);
  for (int i = 0; i < smooth_passes; ++i) pass(false);
}

// Bilinear height and its gradient at (x, y); false off the grid or next to an empty cell.
bool Sample(const cloud::MaxZGrid& g, double x, double y, double* z, Eigen::Vector2d* grad) {
  const double fx = (x - g.x0) / g.cell - 0.5, fy = (y - g.y0) / g.cell - 0.5;
  const double cx = std::floor(fx), cy = std::floor(fy);
  if (!(cx >= 0 && cy >= 0 && cx + 1 < g.width && cy + 1 < g.height)) return false;
  const auto c = static_cast<std::size_t>(cx), r = static_cast<std::size_t>(cy);
  const auto w = static_cast<std::size_t>(g.width);
  const double z00 = g.z[r * w + c], z10 = g.z[r * w + c + 1];
  const double z01 = g.z[(r + 1) * w + c], z11 = g.z[(r + 1) * w + c + 1];
  if (std::isnan(z00) || std::isnan(z10) || std::isnan(z01) || std::isnan(z11)) return false;
  const double a = fx - cx, b = fy - cy;
  *z = (1 - a) * (1 - b) * z00 + a * (1 - b) * z10 + (1 - a) * b * z01 + a * b * z11;
  grad->x() = ((1 - b) * (z10 - z00) + b * (z11 - z01)) / g.cell;
  grad->y() = ((1 - a) * (z01 - z00) + a * (z11 - z10)) / g.cell;
  return true;
}

// The RMS radius of a ~120 m square: beyond it a sample is a block, not a tile.
constexpr double kTileRadiusM = 50;

// Cells of one DSM at most (160 MB of heights): a coarser cell beyond it.
constexpr double kMaxCells = 2e7;

// Gauss-Newton on one DSM: updates d (centred frame) in place. The DSM covers only where the
// source can land (its footprint at `initial` plus a margin, inside the target's), so a stray
// target point far away does not size the grid.
void MatchLevel(const std::vector<Eigen::Vector3d>& dst, const Eigen::Vector2d& tlo,
                const Eigen::Vector2d& thi, const std::vector<Eigen::Vector3d>& q, double cell,
                double gate, double reach, double radius, const SurfaceMatchSettings& s,
                Eigen::Matrix4d& d, SurfaceMatchResult& out) {
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const auto& p : q) {
    lo = lo.cwiseMin(p.head<2>());
    hi = hi.cwiseMax(p.head<2>());
  }
  const double margin = 4 * gate + 4 * cell;
  lo = (lo.array() - margin).max(tlo.array());
  hi = (hi.array() + margin).min(thi.array());
  if (!(lo.x() < hi.x() && lo.y() < hi.y())) return;  // the source lies beside the target
  const double area = (hi.x() - lo.x() + cell) * (hi.y() - lo.y() + cell);
  cell = std::max(cell, std::sqrt(area / kMaxCells));
  cloud::MaxZGrid dsm = cloud::GridFrame(lo.x(), lo.y(), hi.x() + cell, hi.y() + cell, cell);
  cloud::RasterizeMaxZ(dst, &dsm);
  FillAndSmooth(dsm, 2, s.smooth_passes);
  out.converged = false;
  // The scale (similarity) as a 7th unknown about the moved sample's centroid, in metres at
  // the sample's reach so that its column compares with the others'.
  using Vec7 = Eigen::Matrix<double, 7, 1>;
  using Mat7 = Eigen::Matrix<double, 7, 7>;
  const int n = s.estimate_scale ? 7 : 6;
  // A scaled solve runs on blocks only: their rotation columns (lever arms of hundreds of
  // metres) are scaled to a tile's, or the trace-based damping swamps the translation and the
  // scale (a 1 km block's scale ended 1 719 ppm off, 94 ppm so; docs/BENCHMARKS.md). Rigid
  // solves keep their columns (the damping steadies a tile's weak directions).
  const double lever = s.estimate_scale && radius > kTileRadiusM ? kTileRadiusM / radius : 1.0;
  for (int it = 0; it < s.iterations; ++it) {
    if (s.cancel && s.cancel->load()) break;
    Mat7 h = Mat7::Zero();
    Vec7 b = Vec7::Zero();
    const Eigen::Matrix3d r = d.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = d.topRightCorner<3, 1>();
    Eigen::Vector3d mc = Eigen::Vector3d::Zero();
    if (s.estimate_scale) {
      for (const auto& p0 : q) mc += r * p0 + t;
      mc /= static_cast<double>(q.size());
    }
    double sq = 0;
    std::size_t used = 0;
    for (const auto& p0 : q) {
      const Eigen::Vector3d p = r * p0 + t;
      double z;
      Eigen::Vector2d grad;
      if (!Sample(dsm, p.x(), p.y(), &z, &grad)) continue;
      const double res = p.z() - z;
      if (std::abs(res) > gate) continue;
      // d(res) = g . (w x p + v + ds (p - mc)) with g = (-dz/dx, -dz/dy, 1): the row is
      // (p x g, g, g . (p - mc) / reach).
      const Eigen::Vector3d g(-grad.x(), -grad.y(), 1.0);
      Vec7 row;
      row << p.cross(g) * lever, g, g.dot(p - mc) / reach;
      const double wgt = std::abs(res) <= s.huber_m ? 1.0 : s.huber_m / std::abs(res);
      h.noalias() += wgt * row * row.transpose();
      b.noalias() += wgt * res * row;
      sq += res * res;
      ++used;
    }
    out.used = used;
    out.rmse_m = used ? std::sqrt(sq / static_cast<double>(used)) : 0.0;
    if (used < static_cast<std::size_t>(n)) break;
    // Damped: a flat field leaves the horizontal directions free, and they should stay put.
    Twist xi;
    double grow = 0;
    if (s.estimate_scale) {
      h.diagonal().array() += 1e-6 * h.trace() + 1e-9;
      const Vec7 x = h.ldlt().solve(-b);
      xi = x.head<6>();
      grow = std::clamp(x(6) / reach, -s.max_scale_step, s.max_scale_step);
    } else {
      Eigen::Matrix<double, 6, 6> h6 = h.topLeftCorner<6, 6>();
      h6.diagonal().array() += 1e-6 * h6.trace() + 1e-9;
      xi = h6.ldlt().solve(-b.head<6>());
    }
    xi.head<3>() *= lever;
    d = Exp(xi) * d;
    if (s.estimate_scale) {
      Eigen::Matrix4d scale = Eigen::Matrix4d::Identity();
      scale.topLeftCorner<3, 3>() *= 1 + grow;
      scale.topRightCorner<3, 1>() = -grow * mc;
      d = scale * d;
    }
    ++out.iterations;
    if (xi.tail<3>().norm() + (xi.head<3>().norm() + std::abs(grow)) * reach < s.min_update_m) {
      out.converged = true;
      break;
    }
  }
}

}  // namespace

double PointsPerSquareMetre(const cloud::PointCloud& c) {
  if (c.empty()) return 0.0;
  // Occupied 1 m cells: marked in a bitmap over the bounds where it is small next to the cloud
  // (a sort of every point's key took ~0.5 s on a survey block), else counted by sorting.
  const cloud::Bounds b = c.ComputeBounds();
  const double x0 = std::floor(b.min.x()), y0 = std::floor(b.min.y());
  const double w = std::floor(b.max.x()) - x0 + 1, h = std::floor(b.max.y()) - y0 + 1;
  if (w * h <= 4.0 * static_cast<double>(c.size()) + 1e6) {
    const auto width = static_cast<std::size_t>(w);
    std::vector<uint8_t> seen(width * static_cast<std::size_t>(h), 0);
    std::size_t cells = 0;
    for (const auto& p : c.xyz) {
      uint8_t& s = seen[static_cast<std::size_t>(std::floor(p.y()) - y0) * width +
                        static_cast<std::size_t>(std::floor(p.x()) - x0)];
      cells += s == 0;
      s = 1;
    }
    return static_cast<double>(c.size()) / static_cast<double>(cells);
  }
  std::vector<int64_t> keys;
  keys.reserve(c.size());
  for (const auto& p : c.xyz)
    keys.push_back(cloud::PackCell(static_cast<int64_t>(std::floor(p.x())),
                                   static_cast<int64_t>(std::floor(p.y()))));
  std::sort(keys.begin(), keys.end());
  const auto cells = std::unique(keys.begin(), keys.end()) - keys.begin();
  return cells ? static_cast<double>(c.size()) / static_cast<double>(cells) : 0.0;
}

SurfaceMatchResult MatchSurface(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                const Eigen::Matrix4d& initial, const SurfaceMatchSettings& s) {
  if (target.empty()) throw std::invalid_argument("surface matching needs a target");
  SurfaceMatchResult out;
  out.transform = initial;
  if (source.empty()) return out;
  // Centred on the target: georeferenced coordinates lose nothing in the products below.
  const Eigen::Vector3d c = cloud::Centroid(target);
  // The target's footprint (xy bounds) once for every level.
  std::vector<Eigen::Vector3d> dst;
  cloud::ResizeLarge(dst, target.size());
  const unsigned parts = target.size() >= 200000 ? cloud::DefaultThreads() : 1;
  std::vector<Eigen::Vector4d> boxes(parts, Eigen::Vector4d(1e300, 1e300, -1e300, -1e300));
  cloud::ParallelFor(parts, parts, [&](std::size_t part) {
    Eigen::Vector4d& box = boxes[part];
    for (std::size_t i = target.size() * part / parts; i < target.size() * (part + 1) / parts;
         ++i) {
      dst[i] = target.xyz[i] - c;
      box.head<2>() = box.head<2>().cwiseMin(dst[i].head<2>());
      box.tail<2>() = box.tail<2>().cwiseMax(dst[i].head<2>());
    }
  });
  Eigen::Vector2d tlo(1e300, 1e300), thi(-1e300, -1e300);
  for (const Eigen::Vector4d& box : boxes) {
    tlo = tlo.cwiseMin(box.head<2>());
    thi = thi.cwiseMax(box.tail<2>());
  }
  const std::size_t stride =
      std::max<std::size_t>(1, source.size() / std::max<std::size_t>(1, s.max_points));
  const Eigen::Matrix3d r0 = initial.topLeftCorner<3, 3>();
  const Eigen::Vector3d t0 = initial.topRightCorner<3, 1>();
  std::vector<Eigen::Vector3d> q;  // the source at `initial`, centred
  for (std::size_t i = 0; i < source.size(); i += stride) q.push_back(r0 * source.xyz[i] + t0 - c);
  double reach = 0;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : q) {
    reach = std::max(reach, p.head<2>().norm());
    mean += p.head<2>();
  }
  double spread = 0;
  if (!q.empty()) mean /= static_cast<double>(q.size());
  for (const auto& p : q) spread += (p.head<2>() - mean).squaredNorm();
  SurfaceMatchSettings level = s;
  const double radius = q.empty() ? 0 : std::sqrt(spread / static_cast<double>(q.size()));
  level.estimate_scale = s.estimate_scale && radius > s.scale_min_radius_m;
  // Coarse levels first (cells and gates doubled per level): wider gates reach starts a metre
  // or so off, finer cells then resolve edges.
  Eigen::Matrix4d d = Eigen::Matrix4d::Identity();  // the refinement, centred frame
  for (int l = std::max(1, s.levels) - 1; l >= 0; --l) {
    MatchLevel(dst, tlo, thi, q, s.cell_m * (1 << l), s.gate_m * (1 << l), reach, radius, level, d,
               out);
  }
  Eigen::Matrix4d to = Eigen::Matrix4d::Identity(), from = Eigen::Matrix4d::Identity();
  to.topRightCorner<3, 1>() = c;
  from.topRightCorner<3, 1>() = -c;
  out.transform = to * d * from * initial;
  return out;
}

}  // namespace lprnet::solve
