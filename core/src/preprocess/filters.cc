// The PCL-backed filters live here so PCL headers stay out of everything else.
#include "lprnet/preprocess/filters.h"

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "lprnet/cloud/transform.h"

namespace lprnet::preprocess {
namespace {

// PCL works in float32: centre on the cloud's centroid first so millimetres survive.
pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const cloud::PointCloud& c,
                                          const Eigen::Vector3d& origin) {
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  out->resize(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d d = c.xyz[i] - origin;
    (*out)[i] = pcl::PointXYZ(static_cast<float>(d.x()), static_cast<float>(d.y()),
                              static_cast<float>(d.z()));
  }
  return out;
}

int64_t CellKey(double x, double y, double x0, double y0, double cell) {
  const auto i = static_cast<int64_t>(std::floor((x - x0) / cell));
  const auto j = static_cast<int64_t>(std::floor((y - y0) / cell));
  return (i << 32) ^ (j & 0xffffffff);
}

}  // namespace

cloud::PointCloud VoxelDownsample(const cloud::PointCloud& c, double leaf) {
  if (!(leaf > 0)) throw std::invalid_argument("voxel leaf size must be positive");
  cloud::PointCloud out;
  out.crs = c.crs;
  if (c.empty()) return out;
  const Eigen::Vector3d origin = cloud::Centroid(c);
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(ToPcl(c, origin));
  grid.setLeafSize(static_cast<float>(leaf), static_cast<float>(leaf), static_cast<float>(leaf));
  pcl::PointCloud<pcl::PointXYZ> filtered;
  grid.filter(filtered);
  out.xyz.reserve(filtered.size());
  for (const auto& p : filtered) out.xyz.push_back(origin + Eigen::Vector3d(p.x, p.y, p.z));
  return out;
}

std::vector<bool> StatisticalInlierMask(const cloud::PointCloud& c, int mean_k, double stddev_mul) {
  std::vector<bool> keep(c.size(), false);
  if (c.size() <= static_cast<std::size_t>(mean_k)) {
    std::fill(keep.begin(), keep.end(), true);
    return keep;
  }
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(ToPcl(c, cloud::Centroid(c)));
  sor.setMeanK(mean_k);
  sor.setStddevMulThresh(stddev_mul);
  pcl::Indices inliers;
  sor.filter(inliers);
  for (auto i : inliers) keep[static_cast<std::size_t>(i)] = true;
  return keep;
}

void CropToOverlap(cloud::PointCloud& a, cloud::PointCloud& b, const OverlapSettings& s) {
  if (!(s.cell > 0)) throw std::invalid_argument("overlap cell size must be positive");
  if (a.empty() || b.empty()) {
    a.Filter(std::vector<bool>(a.size(), false));
    b.Filter(std::vector<bool>(b.size(), false));
    return;
  }
  const double x0 = std::min(a.ComputeBounds().min.x(), b.ComputeBounds().min.x());
  const double y0 = std::min(a.ComputeBounds().min.y(), b.ComputeBounds().min.y());
  auto occupied = [&](const cloud::PointCloud& c) {
    std::unordered_set<int64_t> cells;
    for (const auto& p : c.xyz) cells.insert(CellKey(p.x(), p.y(), x0, y0, s.cell));
    return cells;
  };
  const auto ca = occupied(a), cb = occupied(b);
  std::unordered_set<int64_t> common;
  for (int64_t k : ca) {
    if (!cb.count(k)) continue;
    const int64_t i = k >> 32, j = static_cast<int32_t>(k & 0xffffffff);
    for (int di = -s.dilate_cells; di <= s.dilate_cells; ++di) {
      for (int dj = -s.dilate_cells; dj <= s.dilate_cells; ++dj) {
        common.insert(((i + di) << 32) ^ ((j + dj) & 0xffffffff));
      }
    }
  }
  auto crop = [&](cloud::PointCloud& c) {
    std::vector<bool> keep(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      keep[i] = common.count(CellKey(c.xyz[i].x(), c.xyz[i].y(), x0, y0, s.cell)) > 0;
    }
    c.Filter(keep);
  };
  crop(a);
  crop(b);
}

std::vector<TileRect> MakeTileGrid(const cloud::Bounds& area, const TileSettings& s) {
  if (area.Empty()) return {};
  const double w = area.max.x() - area.min.x(), h = area.max.y() - area.min.y();
  int nx = s.count_x, ny = s.count_y;
  double tw = 0, th = 0;
  if (s.size > 0) {
    nx = std::max(1, static_cast<int>(std::ceil(w / s.size)));
    ny = std::max(1, static_cast<int>(std::ceil(h / s.size)));
    tw = th = s.size;
  } else {
    if (nx < 1 || ny < 1) throw std::invalid_argument("tile counts must be at least 1");
    tw = w / nx;
    th = h / ny;
  }
  if (s.overlap < 0) throw std::invalid_argument("tile overlap must not be negative");
  std::vector<TileRect> tiles;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      TileRect t;
      t.ix = i;
      t.iy = j;
      t.xmin = area.min.x() + i * tw - s.overlap;
      t.ymin = area.min.y() + j * th - s.overlap;
      // The last row / column reaches the area's edge exactly, so no point is left out.
      t.xmax =
          (i == nx - 1 && s.size <= 0 ? area.max.x() : area.min.x() + (i + 1) * tw) + s.overlap;
      t.ymax =
          (j == ny - 1 && s.size <= 0 ? area.max.y() : area.min.y() + (j + 1) * th) + s.overlap;
      tiles.push_back(t);
    }
  }
  return tiles;
}

std::vector<std::vector<std::size_t>> AssignToTiles(const cloud::PointCloud& c,
                                                    const std::vector<TileRect>& tiles) {
  std::vector<std::vector<std::size_t>> members(tiles.size());
  if (tiles.empty()) return members;
  // The grid is regular (MakeTileGrid): columns and rows are searched separately, so the cost
  // is O(points x log tiles), not O(points x tiles).
  int nx = 0, ny = 0;
  for (const auto& t : tiles) {
    nx = std::max(nx, t.ix + 1);
    ny = std::max(ny, t.iy + 1);
  }
  if (static_cast<std::size_t>(nx) * ny != tiles.size()) {
    throw std::invalid_argument("AssignToTiles expects the full grid of MakeTileGrid");
  }
  std::vector<std::pair<double, double>> cols(nx), rows(ny);
  for (const auto& t : tiles) {
    cols[t.ix] = {t.xmin, t.xmax};
    rows[t.iy] = {t.ymin, t.ymax};
  }
  // Half-open on the upper side, so a point on an edge shared by non-overlapping tiles belongs
  // to one of them; the outermost edge is closed.
  auto spans = [](const std::vector<std::pair<double, double>>& iv, double v, int* first,
                  int* last) {
    const int n = static_cast<int>(iv.size());
    int lo = static_cast<int>(
        std::partition_point(iv.begin(), iv.end(), [v](const auto& r) { return r.second <= v; }) -
        iv.begin());
    if (lo == n && v == iv[n - 1].second) lo = n - 1;
    const int hi = static_cast<int>(
        std::partition_point(iv.begin(), iv.end(), [v](const auto& r) { return r.first <= v; }) -
        iv.begin());
    *first = lo;
    *last = hi - 1;
  };
  for (std::size_t i = 0; i < c.size(); ++i) {
    const auto& p = c.xyz[i];
    int x0, x1, y0, y1;
    spans(cols, p.x(), &x0, &x1);
    spans(rows, p.y(), &y0, &y1);
    for (int iy = y0; iy <= y1; ++iy) {
      if (p.y() < rows[iy].first) continue;
      for (int ix = x0; ix <= x1; ++ix) {
        if (p.x() >= cols[ix].first) members[static_cast<std::size_t>(iy) * nx + ix].push_back(i);
      }
    }
  }
  return members;
}

cloud::PointCloud Subset(const cloud::PointCloud& c, const std::vector<std::size_t>& indices) {
  cloud::PointCloud out;
  out.crs = c.crs;
  out.extra_bytes_stride = c.extra_bytes_stride;
  out.Reserve(indices.size());
  for (std::size_t i : indices) out.AppendPointFrom(c, i);
  return out;
}

}  // namespace lprnet::preprocess
