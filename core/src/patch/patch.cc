#include "lprnet/patch/patch.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>

namespace lprnet::patch {

std::vector<std::size_t> FarthestPointSample(const Points& points, std::size_t m,
                                             std::size_t start) {
  const std::size_t n = points.size();
  if (n == 0 || m == 0) return {};
  if (start >= n) throw std::invalid_argument("FPS start index out of range");
  m = std::min(m, n);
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
