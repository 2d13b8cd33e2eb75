#include "lprnet/patch/patch.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>

namespace lprnet::patch {

namespace {

// FPS's points bucketed in a uniform grid, each cell with its bounds and the largest distance
// to the chosen set among its points, in a max tree over the cells. A new sample can lower a
// point's distance only within the current farthest distance of it, and a cell only where its
// bounds come closer than its own largest distance: late samples touch a few cells, not every
// point (a 60 m tile's pool of 9 216 from 17 k points: ~157 M distance updates before).
class FpsGrid {
 public:
  explicit FpsGrid(const Points& points) : n_(points.size()) {
    Eigen::Vector3f lo = points[0], hi = points[0];
    for (const auto& p : points) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    lo_ = lo;
    // About eight points a cell; flat tiles get few layers in z.
    const Eigen::Vector3d extent = (hi - lo).cast<double>().cwiseMax(1e-6);
    h_ = std::cbrt(extent.prod() / std::max(1.0, static_cast<double>(n_) / 8.0));
    for (;;) {
      for (int a = 0; a < 3; ++a) dims_[a] = static_cast<long>(extent[a] / h_) + 1;
      if (dims_[0] * dims_[1] * dims_[2] <= 2 * static_cast<long>(n_) + 8) break;
      h_ *= 1.25;
    }
    const auto cells = static_cast<std::size_t>(dims_[0] * dims_[1] * dims_[2]);
    std::vector<std::size_t> cell_of(n_);
    begin_.assign(cells + 1, 0);
    for (std::size_t i = 0; i < n_; ++i) {
      cell_of[i] = CellOf(points[i]);
      ++begin_[cell_of[i] + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) begin_[c + 1] += begin_[c];
    std::vector<std::size_t> fill(begin_.begin(), begin_.end() - 1);
    x_.resize(n_);
    y_.resize(n_);
    z_.resize(n_);
    index_.resize(n_);
    slot_.resize(n_);
    best_.assign(n_, std::numeric_limits<float>::infinity());
    for (std::size_t i = 0; i < n_; ++i) {  // ascending index within each cell
      const std::size_t k = fill[cell_of[i]]++;
      x_[k] = points[i].x();
      y_[k] = points[i].y();
      z_[k] = points[i].z();
      index_[k] = i;
      slot_[i] = k;
    }
    box_lo_.resize(cells);
    box_hi_.resize(cells);
    for (std::size_t c = 0; c < cells; ++c) {
      if (begin_[c] == begin_[c + 1]) continue;
      Eigen::Vector3f a = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
      Eigen::Vector3f b = -a;
      for (std::size_t k = begin_[c]; k < begin_[c + 1]; ++k) {
        const Eigen::Vector3f p(x_[k], y_[k], z_[k]);
        a = a.cwiseMin(p);
        b = b.cwiseMax(p);
      }
      box_lo_[c] = a;
      box_hi_[c] = b;
    }
    leaves_ = 1;
    while (leaves_ < cells) leaves_ *= 2;
    tree_.assign(2 * leaves_, Entry{-1.0f, 0});
    for (std::size_t c = 0; c < cells; ++c) Refresh(c);
  }

  // Lowers every distance to the chosen set by the point `chosen`, given the farthest distance
  // (squared) before it: nothing beyond it can change.
  void Add(std::size_t chosen, float far) {
    const std::size_t k0 = slot_[chosen];
    const float cx = x_[k0], cy = y_[k0], cz = z_[k0];
    // A point's float distance is within 1e-6 of the exact one, so a cell whose bounds lie
    // beyond its largest distance by more than that cannot change (the result is the
    // exhaustive scan's to the bit).
    const double reach = std::isinf(far) ? std::numeric_limits<double>::infinity()
                                         : std::sqrt(static_cast<double>(far)) * (1 + 1e-5) + 1e-6;
    long from[3], to[3];
    const float c[3] = {cx, cy, cz};
    for (int a = 0; a < 3; ++a) {
      const double f = std::floor((c[a] - reach - lo_[a]) / h_);
      const double t = std::floor((c[a] + reach - lo_[a]) / h_);
      from[a] = static_cast<long>(std::max(0.0, std::min(f, static_cast<double>(dims_[a] - 1))));
      to[a] = static_cast<long>(std::max(0.0, std::min(t, static_cast<double>(dims_[a] - 1))));
    }
    for (long iz = from[2]; iz <= to[2]; ++iz) {
      for (long iy = from[1]; iy <= to[1]; ++iy) {
        for (long ix = from[0]; ix <= to[0]; ++ix) {
          const auto cell = static_cast<std::size_t>((iz * dims_[1] + iy) * dims_[0] + ix);
          if (begin_[cell] == begin_[cell + 1]) continue;
          const float largest = tree_[leaves_ + cell].best;
          double gap = 0;
          for (int a = 0; a < 3; ++a) {
            const double d = std::max({0.0, static_cast<double>(box_lo_[cell][a]) - c[a],
                                       c[a] - static_cast<double>(box_hi_[cell][a])});
            gap += d * d;
          }
          if (gap * (1 - 1e-5) > largest) continue;
          float* __restrict pb = best_.data();
          const float* __restrict px = x_.data();
          const float* __restrict py = y_.data();
          const float* __restrict pz = z_.data();
          for (std::size_t k = begin_[cell]; k < begin_[cell + 1]; ++k) {
            const float dx = px[k] - cx, dy = py[k] - cy, dz = pz[k] - cz;
            const float d = dx * dx + dy * dy + dz * dz;
            pb[k] = d < pb[k] ? d : pb[k];
          }
          Refresh(cell);
        }
      }
    }
  }

  // The farthest point (lowest index among equals) and its distance.
  std::size_t Farthest(float* far) const {
    *far = tree_[1].best;
    return tree_[1].index;
  }

 private:
  struct Entry {
    float best;
    std::size_t index;
  };
  static bool Better(const Entry& a, const Entry& b) {
    return a.best > b.best || (a.best == b.best && a.index < b.index);
  }
  std::size_t CellOf(const Eigen::Vector3f& p) const {
    long i[3];
    for (int a = 0; a < 3; ++a)
      i[a] = std::min(dims_[a] - 1, std::max(0L, static_cast<long>((p[a] - lo_[a]) / h_)));
    return static_cast<std::size_t>((i[2] * dims_[1] + i[1]) * dims_[0] + i[0]);
  }
  void Refresh(std::size_t cell) {
    Entry e{-1.0f, 0};
    for (std::size_t k = begin_[cell]; k < begin_[cell + 1]; ++k) {
      const Entry p{best_[k], index_[k]};
      if (Better(p, e)) e = p;
    }
    std::size_t at = leaves_ + cell;
    tree_[at] = e;
    for (at /= 2; at >= 1; at /= 2) {
      const Entry& l = tree_[2 * at];
      const Entry& r = tree_[2 * at + 1];
      tree_[at] = Better(r, l) ? r : l;
    }
  }

  std::size_t n_;
  Eigen::Vector3f lo_;
  double h_ = 1;
  long dims_[3] = {1, 1, 1};
  std::vector<std::size_t> begin_, index_, slot_;
  std::vector<float> x_, y_, z_, best_;
  std::vector<Eigen::Vector3f> box_lo_, box_hi_;
  std::size_t leaves_ = 1;
  std::vector<Entry> tree_;
};

// Every distance updated for every sample: cheaper than the grid for a few samples of many
// points, where the first samples' reach spans the whole cloud anyway.
std::vector<std::size_t> ExhaustiveFps(const Points& points, std::size_t m, std::size_t start) {
  const std::size_t n = points.size();
  // Structure of arrays keeps the distance update a tight, vectorisable loop.
  std::vector<float> x(n), y(n), z(n), best(n, std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = points[i].x();
    y[i] = points[i].y();
    z[i] = points[i].z();
  }
  std::vector<std::size_t> chosen;
  chosen.reserve(m);
  std::size_t current = start;
  for (std::size_t s = 0; s < m; ++s) {
    chosen.push_back(current);
    const float cx = x[current], cy = y[current], cz = z[current];
    // Restrict-qualified, branch-free update the compiler vectorises, then a blocked arg-max
    // (lowest index wins ties, so the order is deterministic).
    const float* __restrict px = x.data();
    const float* __restrict py = y.data();
    const float* __restrict pz = z.data();
    float* __restrict pb = best.data();
    for (std::size_t i = 0; i < n; ++i) {
      const float dx = px[i] - cx, dy = py[i] - cy, dz = pz[i] - cz;
      const float d = dx * dx + dy * dy + dz * dz;
      pb[i] = d < pb[i] ? d : pb[i];
    }
    float far = -1.0f;
    for (std::size_t i = 0; i < n; ++i) far = pb[i] > far ? pb[i] : far;
    std::size_t far_index = 0;
    while (pb[far_index] != far) ++far_index;
    current = far_index;
  }
  return chosen;
}

}  // namespace

std::vector<std::size_t> FarthestPointSample(const Points& points, std::size_t m,
                                             std::size_t start) {
  const std::size_t n = points.size();
  if (n == 0 || m == 0) return {};
  if (start >= n) throw std::invalid_argument("FPS start index out of range");
  m = std::min(m, n);
  // The grid needs finite coordinates to place a point in a cell.
  const bool finite = std::all_of(points.begin(), points.end(),
                                  [](const Eigen::Vector3f& p) { return p.allFinite(); });
  if (m < kGridFpsSamples || !finite) return ExhaustiveFps(points, m, start);
  FpsGrid grid(points);
  std::vector<std::size_t> chosen;
  chosen.reserve(m);
  std::size_t current = start;
  float far = std::numeric_limits<float>::infinity();
  for (std::size_t s = 0; s < m; ++s) {
    chosen.push_back(current);
    grid.Add(current, far);
    current = grid.Farthest(&far);
  }
  return chosen;
}

std::vector<std::vector<std::size_t>> KNearest(const Points& points, const Points& queries,
                                               std::size_t k) {
  k = std::min(k, points.size());
  std::vector<std::vector<std::size_t>> result(queries.size());
  std::vector<std::pair<float, std::size_t>> d(points.size());
  for (std::size_t q = 0; q < queries.size(); ++q) {
    for (std::size_t i = 0; i < points.size(); ++i)
      d[i] = {(points[i] - queries[q]).squaredNorm(), i};
    // (distance, index) pairs are a strict order: selecting then sorting the k smallest gives
    // what a partial sort gives, in linear time.
    const auto kth = d.begin() + static_cast<std::ptrdiff_t>(k);
    if (k > 0 && k < d.size()) std::nth_element(d.begin(), kth - 1, d.end());
    std::sort(d.begin(), kth);
    result[q].resize(k);
    for (std::size_t j = 0; j < k; ++j) result[q][j] = d[j].second;
  }
  return result;
}

namespace {

// The points patches take their members from: the block's FPS prefix of n_in points, cut at
// n, n/2, n/4 ... for msFPS (one cloud for kKnn, whose members come from the raw block).
struct Scales {
  std::vector<std::size_t> order;  // FPS order of the block's first n_in points
  std::vector<Points> clouds;
};

std::size_t InputCount(const Points& block, const GroupSettings& s) {
  return std::max({std::min(s.input_points, block.size()), s.groups, s.group_size});
}

Scales MakeScales(const Points& block, const GroupSettings& s) {
  Scales out;
  const std::size_t n_in = InputCount(block, s);
  out.order = FarthestPointSample(block, n_in);
  if (s.grouping != Grouping::kMsFps) return out;
  const std::size_t scales = std::max<std::size_t>(1, s.scales);
  out.clouds.resize(scales);
  for (std::size_t j = 0; j < scales; ++j) {
    const std::size_t n = std::max(s.group_size, n_in >> j);
    for (std::size_t i = 0; i < n && i < out.order.size(); ++i)
      out.clouds[j].push_back(block[out.order[i]]);
  }
  return out;
}

// Members of each centre's patch, relative to that centre.
PatchSet Members(const Points& block, const Scales& sc, const std::vector<Eigen::Vector3f>& centres,
                 const GroupSettings& s) {
  PatchSet p;
  p.groups = centres.size();
  p.group_size = s.group_size;
  p.centres = centres;
  p.relative.reserve(p.groups * s.group_size);
  p.scale.assign(p.groups, 0);
  if (s.grouping == Grouping::kKnn || s.grouping == Grouping::kBall) {
    const auto members = KNearest(block, centres, s.group_size);
    const float r2 = s.ball_radius * s.ball_radius;
    for (std::size_t g = 0; g < p.groups; ++g) {
      const Eigen::Vector3f nearest = block[members[g][0]] - centres[g];
      for (std::size_t i : members[g]) {
        const Eigen::Vector3f q = block[i] - centres[g];
        const bool outside = s.grouping == Grouping::kBall && q.squaredNorm() > r2;
        p.relative.push_back(outside ? nearest : q);
      }
    }
    return p;
  }
  for (std::size_t g = 0; g < p.groups; ++g) {
    const std::size_t j = g % sc.clouds.size();
    p.scale[g] = static_cast<uint8_t>(j);
    const auto members = KNearest(sc.clouds[j], {centres[g]}, s.group_size);
    for (std::size_t i : members[0]) p.relative.push_back(sc.clouds[j][i] - centres[g]);
  }
  return p;
}

void CheckBlock(const Points& block, const GroupSettings& s) {
  if (s.grouping == Grouping::kSoft)
    throw std::invalid_argument("soft patches are made by SoftGroup around given centres");
  if (s.groups == 0 || s.group_size == 0 || block.size() < s.groups ||
      block.size() < s.group_size) {
    throw std::invalid_argument(
        "a block needs at least as many points as groups and as the group "
        "size (it has " +
        std::to_string(block.size()) + ")");
  }
}

}  // namespace

PatchSet Group(const Points& block, const GroupSettings& s) {
  CheckBlock(block, s);
  const Scales sc = MakeScales(block, s);
  std::vector<Eigen::Vector3f> centres;
  centres.reserve(s.groups);
  for (std::size_t g = 0; g < s.groups; ++g) centres.push_back(block[sc.order[g]]);
  return Members(block, sc, centres, s);
}

PatchSet GroupAround(const Points& block, const std::vector<Eigen::Vector3f>& centres,
                     const GroupSettings& s) {
  GroupSettings around = s;
  around.groups = centres.size();
  CheckBlock(block, around);
  // KNN and ball members come from the block itself: no FPS needed around given centres.
  if (s.grouping != Grouping::kMsFps) return Members(block, Scales{}, centres, around);
  return Members(block, MakeScales(block, around), centres, around);
}

std::vector<Eigen::Vector3f> FpsCentres(const Points& block, std::size_t groups) {
  std::vector<Eigen::Vector3f> centres;
  for (std::size_t i : FarthestPointSample(block, groups)) centres.push_back(block[i]);
  return centres;
}

std::vector<SoftLevel> SoftLevels(const Points& block, std::size_t input_points, std::size_t levels,
                                  float radius_factor, const std::vector<SoftLevel>* reference) {
  levels = std::max<std::size_t>(1, levels);
  const auto order = FarthestPointSample(block, std::min(input_points, block.size()));
  std::vector<SoftLevel> out(levels);
  for (std::size_t l = 0; l < levels; ++l) {
    const std::size_t n =
        std::min(order.size(), std::max<std::size_t>(1, input_points >> (2 * (levels - 1 - l))));
    Eigen::Vector2f lo(1e30f, 1e30f), hi(-1e30f, -1e30f);
    for (std::size_t i = 0; i < n; ++i) {
      out[l].pool.push_back(block[order[i]]);
      lo = lo.cwiseMin(block[order[i]].head<2>());
      hi = hi.cwiseMax(block[order[i]].head<2>());
    }
    const float area = std::max(1e-12f, (hi.x() - lo.x()) * (hi.y() - lo.y()));
    out[l].radius = reference && l < reference->size()
                        ? (*reference)[l].radius
                        : radius_factor * std::sqrt(area / static_cast<float>(n));
  }
  return out;
}

PatchSet SoftGroup(const Points& pool, const std::vector<Eigen::Vector3f>& centres,
                   std::size_t group_size, float radius) {
  if (pool.empty() || centres.empty() || !(radius > 0)) {
    throw std::invalid_argument("soft patches need points, centres and a positive radius");
  }
  PatchSet p;
  p.groups = centres.size();
  p.group_size = group_size;
  p.centres = centres;
  p.scale.assign(p.groups, 0);
  p.relative.reserve(p.groups * group_size);
  p.weight.reserve(p.groups * group_size);
  // Members beyond the radius weigh nothing and pool to nothing, so only the pool points
  // within it are looked for, in a grid of radius-sized cells (the solver groups hundreds of
  // times per tile; a full KNN scan of the pool was a fifth of its time). Within the radius
  // the group_size nearest are taken in KNearest's order (distance, then index); the places
  // left over hold zero-weight members at the centre.
  // Cell indices are clamped (no float-to-int overflow on far or non-finite points) and keys
  // keep 21 bits an axis: a cell that wraps onto another only adds candidates the distance
  // test then drops.
  auto cell_of = [&](const Eigen::Vector3f& q) {
    auto index = [&](float v) {
      const double c = std::floor(static_cast<double>(v) / radius);
      return static_cast<int>(std::isfinite(c) ? std::clamp(c, -1e9, 1e9) : 0.0);
    };
    return Eigen::Vector3i(index(q.x()), index(q.y()), index(q.z()));
  };
  auto key_of = [](const Eigen::Vector3i& c) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(c.x()) & 0x1FFFFF) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(c.y()) & 0x1FFFFF) << 21) |
           (static_cast<uint64_t>(static_cast<uint32_t>(c.z()) & 0x1FFFFF));
  };
  std::vector<std::pair<uint64_t, std::size_t>> cells(pool.size());
  for (std::size_t i = 0; i < pool.size(); ++i) cells[i] = {key_of(cell_of(pool[i])), i};
  std::sort(cells.begin(), cells.end());
  std::vector<std::pair<float, std::size_t>> near;
  for (std::size_t g = 0; g < p.groups; ++g) {
    near.clear();
    const Eigen::Vector3i home = cell_of(centres[g]);
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const uint64_t key = key_of(home + Eigen::Vector3i(dx, dy, dz));
          auto it =
              std::lower_bound(cells.begin(), cells.end(), std::make_pair(key, std::size_t{0}));
          for (; it != cells.end() && it->first == key; ++it) {
            const std::size_t i = it->second;
            if (((pool[i] - centres[g]) / radius).squaredNorm() < 1)
              near.emplace_back((pool[i] - centres[g]).squaredNorm(), i);
          }
        }
      }
    }
    const std::size_t k = std::min(group_size, near.size());
    const auto kth = near.begin() + static_cast<std::ptrdiff_t>(k);
    if (k > 0 && k < near.size()) std::nth_element(near.begin(), kth - 1, near.end());
    std::sort(near.begin(), kth);
    for (std::size_t j = 0; j < group_size; ++j) {
      if (j >= k) {
        p.relative.emplace_back(Eigen::Vector3f::Zero());
        p.weight.push_back(0.0f);
        continue;
      }
      const Eigen::Vector3f q = (pool[near[j].second] - centres[g]) / radius;
      const float d2 = q.squaredNorm();
      p.relative.push_back(q);
      p.weight.push_back((1 - d2) * (1 - d2));
    }
  }
  return p;
}

std::vector<double> TokenWeights(const PatchSet& p) {
  std::vector<double> w(p.groups, 0.0);
  if (p.weight.empty()) return w;
  for (std::size_t t = 0; t < p.groups; ++t) {
    for (std::size_t k = 0; k < p.group_size; ++k) w[t] += p.weight[t * p.group_size + k];
  }
  return w;
}

std::vector<uint8_t> Uncovered(const std::vector<double>& moving,
                               const std::vector<double>& reference, double min_share) {
  if (moving.size() != reference.size())
    throw std::invalid_argument("coverage needs one weight per token on both sides");
  std::vector<uint8_t> out(reference.size());
  for (std::size_t t = 0; t < out.size(); ++t)
    out[t] = Covers(moving[t], reference[t], min_share) ? 0 : 1;
  return out;
}

std::vector<double> RobustTokenWeights(const std::vector<double>& residual_norms,
                                       const std::vector<uint8_t>& uncovered, double scale) {
  if (residual_norms.size() != uncovered.size())
    throw std::invalid_argument("robust weights need one residual and one flag per token");
  std::vector<double> covered, out(uncovered.size());
  for (std::size_t t = 0; t < out.size(); ++t) {
    out[t] = uncovered[t] ? 0.0 : 1.0;
    if (!uncovered[t]) covered.push_back(residual_norms[t]);
  }
  if (!(scale > 0) || covered.empty()) return out;
  const auto mid = covered.begin() + static_cast<std::ptrdiff_t>(covered.size() / 2);
  std::nth_element(covered.begin(), mid, covered.end());
  const double c = scale * *mid;
  for (std::size_t t = 0; t < out.size(); ++t)
    if (c > 0 && residual_norms[t] > c) out[t] *= c / residual_norms[t];
  return out;
}

Points Transformed(const Points& points, const Eigen::Matrix4f& m) {
  Points out;
  out.reserve(points.size());
  for (const auto& p : points)
    out.push_back(m.topLeftCorner<3, 3>() * p + m.topRightCorner<3, 1>());
  return out;
}

PatchSet Move(const PatchSet& patches, const Eigen::Matrix3f& r, const Eigen::Vector3f& t) {
  PatchSet out = patches;
  for (auto& c : out.centres) c = r * c + t;
  for (auto& q : out.relative) q = r * q;
  return out;
}

std::vector<bool> HybridMask(const PatchSet& p, const MaskSettings& s, uint64_t seed) {
  const std::size_t g = p.groups;
  std::vector<bool> masked(g, false);
  const auto total = static_cast<std::size_t>(std::lround(std::clamp(s.ratio, 0.0, 1.0) * g));
  const auto blocks =
      static_cast<std::size_t>(std::lround(std::clamp(s.block_share, 0.0, 1.0) * total));
  std::mt19937_64 rng(seed);
  std::size_t count = 0;
  // Contiguous regions: a random seed patch and its nearest neighbours, at several sizes, the
  // way a missing roof or a shadow removes a whole area.
  for (std::size_t region = 0; count < blocks; ++region) {
    std::vector<std::size_t> free;
    for (std::size_t i = 0; i < g; ++i) {
      if (!masked[i]) free.push_back(i);
    }
    const std::size_t centre =
        free[std::uniform_int_distribution<std::size_t>(0, free.size() - 1)(rng)];
    const std::size_t size =
        std::max<std::size_t>(1, blocks >> (1 + region % std::max<std::size_t>(1, s.block_scales)));
    std::sort(free.begin(), free.end(), [&](std::size_t a, std::size_t b) {
      return (p.centres[a] - p.centres[centre]).squaredNorm() <
             (p.centres[b] - p.centres[centre]).squaredNorm();
    });
    for (std::size_t k = 0; k < size && k < free.size() && count < blocks; ++k, ++count) {
      masked[free[k]] = true;
    }
  }
  std::vector<std::size_t> free;
  for (std::size_t i = 0; i < g; ++i) {
    if (!masked[i]) free.push_back(i);
  }
  std::shuffle(free.begin(), free.end(), rng);
  for (std::size_t k = 0; count < total && k < free.size(); ++k, ++count) masked[free[k]] = true;
  return masked;
}

}  // namespace lprnet::patch
