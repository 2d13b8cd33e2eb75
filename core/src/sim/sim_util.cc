#include "sim_util.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "lprnet/cloud/raster.h"

namespace lprnet::sim::detail {
namespace {

int64_t Key(double x, double y, double x0, double y0, double cell) {
  return cloud::PackCell(static_cast<int64_t>(std::floor((x - x0) / cell)),
                         static_cast<int64_t>(std::floor((y - y0) / cell)));
}

}  // namespace

Eigen::Vector3d RandomUnitVector(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(n(rng), n(rng), n(rng));
  } while (v.norm() < 1e-9);
  return v.normalized();
}

// Filters a parallel index list with the same mask as a cloud.
void FilterIndex(std::vector<std::size_t>* index, const std::vector<bool>& keep) {
  if (!index) return;
  std::size_t out = 0;
  for (std::size_t i = 0; i < keep.size(); ++i) {
    if (keep[i]) (*index)[out++] = (*index)[i];
  }
  index->resize(out);
}

double OccludeDiscs(cloud::PointCloud& c, double fraction, std::mt19937_64& rng,
                    std::vector<std::size_t>* origin, double disc_area_fraction) {
  const std::size_t n = c.size();
  const auto target = static_cast<std::size_t>(std::lround(std::clamp(fraction, 0.0, 1.0) * n));
  if (target == 0 || n == 0) return 0.0;
  const cloud::Bounds b = c.ComputeBounds();
  const double area = std::max(1e-6, (b.max.x() - b.min.x()) * (b.max.y() - b.min.y()));
  const double radius = std::sqrt(disc_area_fraction * area / M_PI);
  std::vector<bool> keep(n, true);
  std::size_t removed = 0;
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  std::vector<std::pair<double, std::size_t>> inside;
  while (removed < target) {
    const Eigen::Vector3d centre = c.xyz[pick(rng)];
    inside.clear();
    for (std::size_t i = 0; i < n; ++i) {
      if (!keep[i]) continue;
      const double d = (c.xyz[i].head<2>() - centre.head<2>()).norm();
      if (d <= radius) inside.emplace_back(d, i);
    }
    if (inside.empty()) continue;
    // Nearest first, so the last disc is cut exactly at the requested count.
    std::sort(inside.begin(), inside.end());
    for (const auto& [d, i] : inside) {
      if (removed == target) break;
      keep[i] = false;
      ++removed;
    }
  }
  c.Filter(keep);
  FilterIndex(origin, keep);
  return static_cast<double>(removed) / static_cast<double>(n);
}

cloud::PointCloud PhotogrammetryLike(const cloud::PointCloud& lidar, const HeteroProtocol& p,
                                     std::mt19937_64& rng, double* removed,
                                     std::vector<std::size_t>* origin) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const cloud::Bounds b = lidar.ComputeBounds();
  const double x0 = b.min.x(), y0 = b.min.y(), cell = p.top_cell_m;

  // Top surface: a camera sees only the highest surface of each cell.
  std::unordered_map<int64_t, double> top;
  for (const auto& q : lidar.xyz) {
    auto [it, fresh] = top.emplace(Key(q.x(), q.y(), x0, y0, cell), q.z());
    if (!fresh) it->second = std::max(it->second, q.z());
  }
  cloud::PointCloud out;
  out.crs = lidar.crs;
  if (origin) origin->clear();
  std::vector<std::size_t> kept;
  for (std::size_t i = 0; i < lidar.size(); ++i) {
    const auto& q = lidar.xyz[i];
    if (q.z() >= top[Key(q.x(), q.y(), x0, y0, cell)] - p.top_band_m) kept.push_back(i);
  }
  // Smoothed edges: dense matching blurs depth discontinuities over a few pixels.
  std::unordered_map<int64_t, std::pair<double, int>> sums;
  for (std::size_t i : kept) {
    auto& s = sums[Key(lidar.xyz[i].x(), lidar.xyz[i].y(), x0, y0, cell)];
    s.first += lidar.xyz[i].z();
    s.second += 1;
  }
  // Uneven density: a smooth random field of keep probabilities.
  const double kx = 2 * M_PI / (20 + 40 * unit(rng)), ky = 2 * M_PI / (20 + 40 * unit(rng));
  const double px = 2 * M_PI * unit(rng), py = 2 * M_PI * unit(rng);
  std::normal_distribution<double> nh(0.0, p.sigma_h_m), nv(0.0, p.sigma_v_m);
  const bool rgb = !lidar.rgb.empty();
  for (std::size_t i : kept) {
    const auto& q = lidar.xyz[i];
    const double field =
        0.5 + 0.5 * std::sin(kx * (q.x() - x0) + px) * std::sin(ky * (q.y() - y0) + py);
    if (unit(rng) > p.min_keep + (1.0 - p.min_keep) * field) continue;
    const int64_t k = Key(q.x(), q.y(), x0, y0, cell);
    const int64_t ci = cloud::CellI(k), cj = cloud::CellJ(k);
    double sum = 0;
    int count = 0;
    for (int di = -1; di <= 1; ++di) {
      for (int dj = -1; dj <= 1; ++dj) {
        auto it = sums.find(cloud::PackCell(ci + di, cj + dj));
        if (it == sums.end()) continue;
        sum += it->second.first;
        count += it->second.second;
      }
    }
    const double z = (1.0 - p.smooth_weight) * q.z() + p.smooth_weight * (sum / count);
    out.xyz.emplace_back(q.x() + nh(rng), q.y() + nh(rng), z + nv(rng));
    if (rgb) out.rgb.push_back(lidar.rgb[i]);
    if (origin) origin->push_back(i);
  }
  // Holes where reconstruction failed (water, uniform roofs, shadow).
  const double area = std::max(1e-6, (b.max.x() - b.min.x()) * (b.max.y() - b.min.y()));
  for (int h = 0; h < p.holes && !out.empty(); ++h) {
    const Eigen::Vector3d centre =
        out.xyz[std::uniform_int_distribution<std::size_t>(0, out.size() - 1)(rng)];
    const double radius = std::sqrt((0.005 + 0.015 * unit(rng)) * area / M_PI);
    std::vector<bool> keep(out.size());
    for (std::size_t i = 0; i < out.size(); ++i) {
      keep[i] = (out.xyz[i].head<2>() - centre.head<2>()).norm() > radius;
    }
    out.Filter(keep);
    FilterIndex(origin, keep);
  }
  // Outliers from mismatched pixels: lifted or dropped by 2-10 m.
  for (auto& q : out.xyz) {
    if (unit(rng) < p.outlier_fraction) q.z() += (unit(rng) < 0.5 ? -1 : 1) * (2 + 8 * unit(rng));
  }
  if (removed) *removed = 1.0 - static_cast<double>(out.size()) / static_cast<double>(lidar.size());
  return out;
}

cloud::PointCloud SurfaceModel(const cloud::PointCloud& lidar, const SurfaceProtocol& p,
                               std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const cloud::Bounds b = lidar.ComputeBounds();
  const double x0 = b.min.x(), y0 = b.min.y(), cell = p.cell_m;
  const auto nx = static_cast<int64_t>(std::ceil((b.max.x() - x0) / cell)) + 1;
  const auto ny = static_cast<int64_t>(std::ceil((b.max.y() - y0) / cell)) + 1;
  // The visible surface: the highest return of each cell; a camera sees nothing below it.
  std::vector<double> top(static_cast<std::size_t>(nx * ny), NAN);
  const auto at = [&](int64_t i, int64_t j) -> double& {
    return top[static_cast<std::size_t>(j * nx + i)];
  };
  for (const auto& q : lidar.xyz) {
    double& z =
        at(static_cast<int64_t>((q.x() - x0) / cell), static_cast<int64_t>((q.y() - y0) / cell));
    z = std::isnan(z) ? q.z() : std::max(z, q.z());
  }
  // Dense matching interpolates small gaps (up to two cells) and blurs edges.
  std::vector<double> surface(top.size(), NAN);
  for (int64_t j = 0; j < ny; ++j) {
    for (int64_t i = 0; i < nx; ++i) {
      const int reach = std::isnan(at(i, j)) ? 2 : p.blur_cells;
      double sum = 0;
      int count = 0;
      for (int64_t dj = -reach; dj <= reach; ++dj) {
        for (int64_t di = -reach; di <= reach; ++di) {
          if (i + di < 0 || j + dj < 0 || i + di >= nx || j + dj >= ny) continue;
          const double z = at(i + di, j + dj);
          if (std::isnan(z)) continue;
          sum += z;
          ++count;
        }
      }
      if (count > 0) surface[static_cast<std::size_t>(j * nx + i)] = sum / count;
    }
  }
  const auto height = [&](double x, double y) {
    const auto i = static_cast<int64_t>((x - x0) / cell), j = static_cast<int64_t>((y - y0) / cell);
    if (i < 0 || j < 0 || i >= nx || j >= ny) return static_cast<double>(NAN);
    return surface[static_cast<std::size_t>(j * nx + i)];
  };
  // New samples, never the LiDAR's returns, at a smoothly varying density.
  const double kx = 2 * M_PI / (20 + 40 * unit(rng)), ky = 2 * M_PI / (20 + 40 * unit(rng));
  const double px = 2 * M_PI * unit(rng), py = 2 * M_PI * unit(rng);
  const double sigma_v = p.min_sigma_v_m + (p.max_sigma_v_m - p.min_sigma_v_m) * unit(rng);
  std::normal_distribution<double> nh(0.0, p.sigma_h_m), nv(0.0, sigma_v);
  const double w = b.max.x() - x0, h = b.max.y() - y0;
  const auto n = static_cast<std::size_t>(std::max(0.0, w * h * p.density));
  cloud::PointCloud out;
  out.crs = lidar.crs;
  for (std::size_t k = 0; k < n; ++k) {
    const double x = x0 + w * unit(rng), y = y0 + h * unit(rng);
    const double field = 0.5 + 0.5 * std::sin(kx * (x - x0) + px) * std::sin(ky * (y - y0) + py);
    if (unit(rng) > p.min_keep + (1.0 - p.min_keep) * field) continue;
    const double z = height(x, y);
    if (std::isnan(z)) continue;
    out.xyz.emplace_back(x + nh(rng), y + nh(rng), z + nv(rng));
  }
  // Holes where reconstruction failed (water, uniform roofs, shadow).
  const double area = std::max(1e-6, w * h);
  for (int k = 0; k < p.holes && !out.empty(); ++k) {
    const Eigen::Vector3d centre =
        out.xyz[std::uniform_int_distribution<std::size_t>(0, out.size() - 1)(rng)];
    const double radius = std::sqrt((0.005 + 0.015 * unit(rng)) * area / M_PI);
    std::vector<bool> keep(out.size());
    for (std::size_t i = 0; i < out.size(); ++i)
      keep[i] = (out.xyz[i].head<2>() - centre.head<2>()).norm() > radius;
    out.Filter(keep);
  }
  // Gross outliers from mismatched pixels, spread from 5 m below to 10 m above the scene.
  for (auto& q : out.xyz) {
    if (unit(rng) < p.outlier_fraction)
      q.z() = b.min.z() - 5 + (b.max.z() - b.min.z() + 15) * unit(rng);
  }
  return out;
}

}  // namespace lprnet::sim::detail
