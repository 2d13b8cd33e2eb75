#include "lprnet/preprocess/filters.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "../common/centred_kdtree.h"
#include "lprnet/cloud/large_buffer.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/raster.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::preprocess {
namespace {

int64_t CellKey(double x, double y, double x0, double y0, double cell) {
  const auto i = static_cast<int64_t>(std::floor((x - x0) / cell));
  const auto j = static_cast<int64_t>(std::floor((y - y0) / cell));
  return cloud::PackCell(i, j);
}

// Pairs in index order sorted by key, stably (equal keys keep their index order: the order of
// sorting the pairs themselves), by LSD radix passes of 11 bits, only as many as the largest key
// needs: a survey block's 10 M keys take three passes instead of a comparison sort's ~20.
void SortByKey(std::vector<std::pair<uint64_t, uint32_t>>& v) {
  uint64_t max_key = 0;
  for (const auto& e : v) max_key = std::max(max_key, e.first);
  constexpr int kBits = 11;
  constexpr uint64_t kMask = (uint64_t{1} << kBits) - 1;
  std::vector<std::pair<uint64_t, uint32_t>> scratch;
  cloud::ResizeLarge(scratch, v.size());
  std::vector<std::size_t> start(kMask + 1);
  for (int shift = 0; shift < 64 && (max_key >> shift) != 0; shift += kBits) {
    std::fill(start.begin(), start.end(), 0);
    for (const auto& e : v) ++start[(e.first >> shift) & kMask];
    std::size_t sum = 0;
    for (std::size_t& s : start) sum += std::exchange(s, sum);
    for (const auto& e : v) scratch[start[(e.first >> shift) & kMask]++] = e;
    v.swap(scratch);
  }
}

}  // namespace

// The grid and the arithmetic follow PCL's VoxelGrid (float32 cells of the centred cloud, one
// centroid per occupied cell, cells in z-, then y-, then x-major order), so results match the
// filter this replaced (tests/core/preprocess_test.cc compares them); 64-bit cell indices do
// not overflow where PCL's int ones give up.
cloud::PointCloud UpperSurface(const cloud::PointCloud& c, double cell) {
  if (!(cell > 0) || !std::isfinite(cell))
    throw std::invalid_argument("surface cell size must be positive");
  if (c.empty()) return c;
  const Eigen::Vector3d origin = cloud::Centroid(c);
  std::unordered_map<int64_t, std::size_t> highest;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d d = (c.xyz[i] - origin) / cell;
    if (!(d.head<2>().cwiseAbs().maxCoeff() < 2e9))
      throw std::invalid_argument("surface cell too small for the cloud's extent");
    const int64_t key = cloud::PackCell(static_cast<int64_t>(std::floor(d.x())),
                                        static_cast<int64_t>(std::floor(d.y())));
    auto [it, fresh] = highest.emplace(key, i);
    if (!fresh && c.xyz[i].z() > c.xyz[it->second].z()) it->second = i;
  }
  std::vector<bool> keep(c.size(), false);
  for (const auto& [key, i] : highest) keep[i] = true;
  cloud::PointCloud out = c;
  out.Filter(keep);
  return out;
}

cloud::PointCloud VoxelDownsample(const cloud::PointCloud& c, double leaf) {
  if (!(leaf > 0) || !std::isfinite(leaf))
    throw std::invalid_argument("voxel leaf size must be positive");
  cloud::PointCloud out;
  out.crs = c.crs;
  if (c.empty()) return out;
  const Eigen::Vector3d origin = cloud::Centroid(c);
  const float inverse = 1.0f / static_cast<float>(leaf);
  const std::size_t n = c.size();
  // The passes over the points run on contiguous slices, one per core, and the keys are radix
  // sorted: the same order, sums and output as one thread's sort (a survey block's 10 M points
  // took ~3 s, 1.6 s of it a comparison sort).
  const unsigned parts = n >= 200000 ? cloud::DefaultThreads() : 1;
  const auto first = [&](std::size_t part) { return n * part / parts; };
  // The float32 offset of a point and its cell, computed again wherever needed (buffers of
  // them cost more in fresh pages than the arithmetic).
  const auto offset = [&](std::size_t i) -> Eigen::Vector3f {
    return (c.xyz[i] - origin).cast<float>();
  };
  const auto cell_of = [&](const Eigen::Vector3f& q, int k) {
    return static_cast<int64_t>(std::floor(q[k] * inverse));
  };
  using Range = std::array<std::array<int64_t, 3>, 2>;
  std::vector<Range> ranges(
      parts, Range{{{INT64_MAX, INT64_MAX, INT64_MAX}, {INT64_MIN, INT64_MIN, INT64_MIN}}});
  cloud::ParallelFor(parts, parts, [&](std::size_t part) {
    auto& [lo, hi] = ranges[part];
    for (std::size_t i = first(part); i < first(part + 1); ++i) {
      const Eigen::Vector3f q = offset(i);
      // A cell index must fit its integer (a tiny leaf over a wide cloud would not).
      if (!(q.cwiseAbs().maxCoeff() * inverse < 1e15f))
        throw std::invalid_argument("voxel leaf too small for the cloud's extent");
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], cell_of(q, k));
        hi[k] = std::max(hi[k], cell_of(q, k));
      }
    }
  });
  std::array<int64_t, 3> lo = ranges[0][0], hi = ranges[0][1];
  for (const auto& r : ranges) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], r[0][k]);
      hi[k] = std::max(hi[k], r[1][k]);
    }
  }
  const auto nx = static_cast<uint64_t>(hi[0] - lo[0] + 1);
  const auto ny = static_cast<uint64_t>(hi[1] - lo[1] + 1);
  std::vector<std::pair<uint64_t, uint32_t>> order;
  cloud::ResizeLarge(order, n);
  cloud::ParallelFor(parts, parts, [&](std::size_t part) {
    for (std::size_t i = first(part); i < first(part + 1); ++i) {
      const Eigen::Vector3f q = offset(i);
      const auto x = static_cast<uint64_t>(cell_of(q, 0) - lo[0]);
      const auto y = static_cast<uint64_t>(cell_of(q, 1) - lo[1]);
      const auto z = static_cast<uint64_t>(cell_of(q, 2) - lo[2]);
      order[i] = {x + nx * (y + ny * z), static_cast<uint32_t>(i)};
    }
  });
  SortByKey(order);
  // Each slice of cells starts where a cell starts, so no cell is split between two.
  std::vector<std::size_t> from(parts + 1, n);
  for (unsigned part = 0; part < parts; ++part) {
    std::size_t a = first(part);
    while (a > 0 && a < n && order[a].first == order[a - 1].first) ++a;
    from[part] = std::max(a, part ? from[part - 1] : 0);
  }
  std::vector<std::vector<Eigen::Vector3d>> centres(parts);
  cloud::ParallelFor(parts, parts, [&](std::size_t part) {
    for (std::size_t a = from[part]; a < from[part + 1];) {
      std::size_t b = a;
      Eigen::Vector3f sum = Eigen::Vector3f::Zero();
      for (; b < n && order[b].first == order[a].first; ++b) sum += offset(order[b].second);
      centres[part].push_back(origin + (sum / static_cast<float>(b - a)).cast<double>());
      a = b;
    }
  });
  std::size_t total = 0;
  for (const auto& v : centres) total += v.size();
  out.xyz.reserve(total);
  for (const auto& v : centres) out.xyz.insert(out.xyz.end(), v.begin(), v.end());
  return out;
}

// As PCL's StatisticalOutlierRemoval: a point's score is the mean distance to its mean_k nearest
// neighbours; points scoring above mean + stddev_mul * stddev of all scores are outliers.
std::vector<bool> StatisticalInlierMask(const cloud::PointCloud& c, int mean_k, double stddev_mul) {
  std::vector<bool> keep(c.size(), true);
  if (mean_k < 1) throw std::invalid_argument("mean_k must be positive");
  if (c.size() <= static_cast<std::size_t>(mean_k)) return keep;
  const detail::CentredKdTree tree(c);
  std::vector<float> score(c.size());
  std::vector<uint32_t> index;
  std::vector<float> squared;
  double sum = 0, sum_sq = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const std::size_t n = tree.KNearestCentred(
        c.xyz[i] - tree.origin(), static_cast<std::size_t>(mean_k) + 1, &index, &squared);
    float d = 0;
    for (std::size_t k = 1; k < n; ++k) d += std::sqrt(squared[k]);  // the first is the point
    score[i] = d / static_cast<float>(mean_k);
    sum += score[i];
    sum_sq += static_cast<double>(score[i]) * score[i];
  }
  const double n = static_cast<double>(c.size());
  const double mean = sum / n;
  const double stddev = std::sqrt(std::max(0.0, (sum_sq - sum * sum / n) / (n - 1)));
  const double threshold = mean + stddev_mul * stddev;
  for (std::size_t i = 0; i < c.size(); ++i) keep[i] = score[i] <= threshold;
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
    const int64_t i = cloud::CellI(k), j = cloud::CellJ(k);
    for (int di = -s.dilate_cells; di <= s.dilate_cells; ++di) {
      for (int dj = -s.dilate_cells; dj <= s.dilate_cells; ++dj) {
        common.insert(cloud::PackCell(i + di, j + dj));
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
