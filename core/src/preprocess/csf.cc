#include "lprnet/preprocess/csf.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <stdexcept>

#include "lprnet/cloud/parallel.h"

namespace lprnet::preprocess {
namespace {

// Gravity in the cloth's own units; with the default time step a particle falls 0.085 m in its
// first iteration and accelerates from there (the original CSF uses the same constant).
constexpr double kGravity = 0.2;
constexpr double kDamping = 0.01;
// The cloth has settled when no movable particle moved more than this in one iteration.
constexpr double kSettled = 0.005;
// Cloth resolution (m) at which the time step means what it means in the original CSF.
constexpr double kReferenceResolution = 1.0;

// The cloth over the inverted cloud, as flat arrays indexed row by row (i + j * nx).
struct Cloth {
  int nx = 0, ny = 0;
  double x0 = 0, y0 = 0, step = 1;
  std::vector<double> z, z_prev, ihv;  // height, previous height, intersection height value
  std::vector<uint8_t> movable;
  std::size_t index(int i, int j) const { return static_cast<std::size_t>(j) * nx + i; }
};

// Calls f(n) for the 4-neighbours n of particle k that lie on the grid.
template <typename F>
void ForEachNeighbour(const Cloth& c, std::size_t k, F&& f) {
  const int i = static_cast<int>(k % c.nx), j = static_cast<int>(k / c.nx);
  if (i > 0) f(k - 1);
  if (i + 1 < c.nx) f(k + 1);
  if (j > 0) f(k - c.nx);
  if (j + 1 < c.ny) f(k + c.nx);
}

// Fills cells no point fell into with the value of the nearest filled cell (breadth-first,
// so the cost is one visit per particle).
void FillEmpty(Cloth& c, const std::vector<uint8_t>& filled) {
  std::deque<std::size_t> queue;
  std::vector<uint8_t> done = filled;
  for (std::size_t k = 0; k < done.size(); ++k) {
    if (done[k]) queue.push_back(k);
  }
  while (!queue.empty()) {
    const std::size_t k = queue.front();
    queue.pop_front();
    ForEachNeighbour(c, k, [&](std::size_t n) {
      if (done[n]) return;
      done[n] = 1;
      c.ihv[n] = c.ihv[k];
      queue.push_back(n);
    });
  }
}

// Runs f(first, last) over `threads` contiguous slices of [0, n): rows or columns of the cloth.
template <typename F>
void Slices(int n, unsigned threads, F&& f) {
  cloud::ParallelFor(threads, threads, [&](std::size_t w) {
    f(static_cast<int>(n * w / threads), static_cast<int>(n * (w + 1) / threads));
  });
}

// One internal-force pass over the edges p-q of the grid. Rigidness r repeats the halving step
// of the paper r times: a particle tied to a settled one closes 1 - 2^-r of the gap, two movable
// particles close it together (each half of that), as in the paper's Eq. for d = 1/2 b (p - p0).
// Only the columns [lo, hi] of each row can hold movable particles; settled parts of the cloth
// cost nothing, which keeps the cost proportional to what still moves. A horizontal edge touches
// one row and a vertical edge one column, so rows (then columns) are swept in parallel with the
// very same arithmetic as one thread's sweep.
// `step_row(j)` runs first on each row, in the same slice: a row's gravity step and its
// horizontal sweeps touch that row alone, so they share one pass over its memory.
template <typename StepRow>
void SatisfyConstraints(Cloth& c, const std::vector<int>& lo, const std::vector<int>& hi,
                        double single_move, double double_move, unsigned threads,
                        StepRow&& step_row) {
  auto relax = [&](std::size_t p, std::size_t q) {
    const uint8_t mp = c.movable[p], mq = c.movable[q];
    if (!(mp | mq)) return;
    const double gap = c.z[q] - c.z[p];
    if (mp && mq) {
      c.z[p] += double_move * gap;
      c.z[q] -= double_move * gap;
    } else if (mp) {
      c.z[p] += single_move * gap;
    } else {
      c.z[q] -= single_move * gap;
    }
  };
  // In-place sweeps carry a correction along the sweep direction, so each axis is swept both
  // ways: support from every side of a gap reaches into it within one iteration.
  Slices(c.ny, threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      step_row(j);
      if (lo[j] > hi[j]) continue;
      const int a = std::max(lo[j] - 1, 0), b = std::min(hi[j], c.nx - 2);
      for (int i = a; i <= b; ++i) relax(c.index(i, j), c.index(i + 1, j));
      for (int i = b; i >= a; --i) relax(c.index(i, j), c.index(i + 1, j));
    }
  });
  Slices(c.nx, threads, [&](int i0, int i1) {
    auto vertical = [&](int j) {
      const int a = std::max(std::min(lo[j], lo[j + 1]), i0);
      const int b = std::min(std::max(hi[j], hi[j + 1]), i1 - 1);
      for (int i = a; i <= b; ++i) relax(c.index(i, j), c.index(i, j + 1));
    };
    for (int j = 0; j + 1 < c.ny; ++j) vertical(j);
    for (int j = c.ny - 2; j >= 0; --j) vertical(j);
  });
}

// Slope smoothing (the paper's post-processing): a movable particle next to a settled one whose
// height is within height_threshold of its own intersection height is put on the surface,
// and the check spreads from there.
void SmoothSlopes(Cloth& c, double height_threshold) {
  std::deque<std::size_t> queue;
  for (std::size_t k = 0; k < c.z.size(); ++k) {
    if (!c.movable[k]) queue.push_back(k);
  }
  while (!queue.empty()) {
    const std::size_t k = queue.front();
    queue.pop_front();
    ForEachNeighbour(c, k, [&](std::size_t n) {
      if (!c.movable[n] || std::abs(c.ihv[n] - c.z[k]) >= height_threshold) return;
      c.z[n] = c.ihv[n];
      c.movable[n] = 0;
      queue.push_back(n);
    });
  }
}

}  // namespace

CsfResult ClothSimulationFilter(const cloud::PointCloud& cloud, const CsfSettings& s) {
  if (!(s.cloth_resolution > 0) || s.rigidness < 1 || s.rigidness > 3 || !(s.time_step > 0) ||
      s.iterations < 1 || !(s.class_threshold > 0)) {
    throw std::invalid_argument(
        "CSF settings out of range: cloth resolution > 0, rigidness 1-3, time step > 0, "
        "iterations >= 1, class threshold > 0");
  }
  CsfResult result;
  result.ground.assign(cloud.size(), 0);
  if (cloud.empty()) return result;
  const double hs = cloud.crs.linear_unit_m > 0 ? cloud.crs.linear_unit_m : 1.0;
  const double vs = cloud.crs.vertical_unit_m > 0 ? cloud.crs.vertical_unit_m : 1.0;
  const cloud::Bounds b = cloud.ComputeBounds();

  // Work in metres relative to the bounds' corner; z is inverted so the ground is on top.
  Cloth c;
  c.step = s.cloth_resolution;
  const int margin = 2;
  const double width = (b.max.x() - b.min.x()) * hs, height = (b.max.y() - b.min.y()) * hs;
  const auto size_cloth = [&] {
    c.x0 = -margin * c.step;
    c.y0 = -margin * c.step;
    c.nx = static_cast<int>(std::ceil(width / c.step)) + 2 * margin + 1;
    c.ny = static_cast<int>(std::ceil(height / c.step)) + 2 * margin + 1;
  };
  size_cloth();
  const double coarsest = s.coarsest_resolution > 0 ? std::max(s.coarsest_resolution, c.step)
                                                    : std::numeric_limits<double>::infinity();
  while (s.max_particles > 0 && static_cast<double>(c.nx) * c.ny > s.max_particles &&
         c.step < coarsest) {
    c.step = std::min(
        coarsest, c.step * std::sqrt(static_cast<double>(c.nx) * c.ny / s.max_particles) * 1.01);
    size_cloth();
  }
  result.resolution = c.step;
  if (static_cast<double>(c.nx) * c.ny > 2e8) {
    throw std::invalid_argument(
        "CSF cloth would need more than 2e8 particles; raise the resolution");
  }
  const std::size_t np = static_cast<std::size_t>(c.nx) * c.ny;
  result.particles = np;
  c.ihv.assign(np, -std::numeric_limits<double>::infinity());
  std::vector<uint8_t> filled(np, 0);
  double top = -std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < cloud.size(); ++k) {
    const auto& p = cloud.xyz[k];
    const double u = (p.x() - b.min.x()) * hs - c.x0, v = (p.y() - b.min.y()) * hs - c.y0;
    const int i = std::clamp(static_cast<int>(std::lround(u / c.step)), 0, c.nx - 1);
    const int j = std::clamp(static_cast<int>(std::lround(v / c.step)), 0, c.ny - 1);
    const std::size_t cell = c.index(i, j);
    const double inverted = -(p.z() - b.min.z()) * vs;
    c.ihv[cell] = std::max(c.ihv[cell], inverted);
    filled[cell] = 1;
    top = std::max(top, inverted);
  }
  FillEmpty(c, filled);

  c.z.assign(np, top + 0.5);
  c.z_prev = c.z;
  c.movable.assign(np, 1);
  // Scaled with the resolution squared: a grid cloth's sag over a gap of fixed width in metres
  // grows with (width / resolution)^2, so without this a 0.5 m cloth sinks onto roofs that a
  // 1 m cloth spans. The time step keeps its published meaning for a 1 m cloth.
  const double displacement = kGravity * s.time_step * s.time_step *
                              (c.step / kReferenceResolution) * (c.step / kReferenceResolution);
  const double single_move = 1.0 - std::pow(0.5, s.rigidness);
  const double double_move = single_move / 2.0;
  // Per row, the span of columns that still holds movable particles (empty when lo > hi).
  std::vector<int> lo(c.ny, 0), hi(c.ny, c.nx - 1);
  // Large cloths run on every core (small ones would pay more for the threads than they save).
  const unsigned threads = np >= 200000 ? std::min(cloud::DefaultThreads(), 16u) : 1u;
  std::vector<double> slice_change(threads);
  std::vector<std::size_t> slice_movable(threads);
  int it = 0;
  for (; it < s.iterations; ++it) {
    SatisfyConstraints(c, lo, hi, single_move, double_move, threads, [&](int j) {
      for (int i = lo[j]; i <= hi[j]; ++i) {
        const std::size_t k = c.index(i, j);
        if (!c.movable[k]) continue;
        const double z = c.z[k];
        c.z[k] = z + (z - c.z_prev[k]) * (1.0 - kDamping) - displacement;
        c.z_prev[k] = z;
      }
    });
    cloud::ParallelFor(threads, threads, [&](std::size_t w) {
      const int j0 = static_cast<int>(c.ny * w / threads);
      const int j1 = static_cast<int>(c.ny * (w + 1) / threads);
      double max_change = 0;
      std::size_t still_movable = 0;
      for (int j = j0; j < j1; ++j) {
        int new_lo = c.nx, new_hi = -1;
        for (int i = lo[j]; i <= hi[j]; ++i) {
          const std::size_t k = c.index(i, j);
          if (!c.movable[k]) continue;
          if (c.z[k] <= c.ihv[k]) {
            c.z[k] = c.ihv[k];
            c.movable[k] = 0;
            continue;
          }
          ++still_movable;
          new_lo = std::min(new_lo, i);
          new_hi = i;
          max_change = std::max(max_change, std::abs(c.z[k] - c.z_prev[k]));
        }
        lo[j] = new_lo;
        hi[j] = new_hi;
      }
      slice_change[w] = max_change;
      slice_movable[w] = still_movable;
    });
    const double max_change = *std::max_element(slice_change.begin(), slice_change.end());
    std::size_t still_movable = 0;
    for (std::size_t m : slice_movable) still_movable += m;
    if (still_movable == 0 || (it > 0 && max_change < kSettled)) {
      ++it;
      break;
    }
  }
  result.iterations = it;
  if (s.slope_smoothing) SmoothSlopes(c, s.height_threshold);

  // A point is ground when it lies within the threshold of the cloth, interpolated bilinearly.
  for (std::size_t k = 0; k < cloud.size(); ++k) {
    const auto& p = cloud.xyz[k];
    const double u = ((p.x() - b.min.x()) * hs - c.x0) / c.step;
    const double v = ((p.y() - b.min.y()) * hs - c.y0) / c.step;
    const int i = std::clamp(static_cast<int>(std::floor(u)), 0, c.nx - 2);
    const int j = std::clamp(static_cast<int>(std::floor(v)), 0, c.ny - 2);
    const double fu = std::clamp(u - i, 0.0, 1.0), fv = std::clamp(v - j, 0.0, 1.0);
    const double h = (1 - fu) * (1 - fv) * c.z[c.index(i, j)] +
                     fu * (1 - fv) * c.z[c.index(i + 1, j)] +
                     (1 - fu) * fv * c.z[c.index(i, j + 1)] + fu * fv * c.z[c.index(i + 1, j + 1)];
    const double inverted = -(p.z() - b.min.z()) * vs;
    if (std::abs(h - inverted) < s.class_threshold) {
      result.ground[k] = 1;
      ++result.ground_count;
    }
  }
  return result;
}

BinaryAgreement CompareLabels(const std::vector<uint8_t>& predicted,
                              const std::vector<uint8_t>& reference) {
  if (predicted.size() != reference.size()) {
    throw std::invalid_argument("CompareLabels: label vectors differ in length");
  }
  BinaryAgreement a;
  for (std::size_t k = 0; k < predicted.size(); ++k) {
    const bool p = predicted[k] != 0, r = reference[k] != 0;
    if (p && r)
      ++a.true_positive;
    else if (p)
      ++a.false_positive;
    else if (r)
      ++a.false_negative;
    else
      ++a.true_negative;
  }
  const double n = static_cast<double>(predicted.size());
  if (n == 0) return a;
  const double po = (a.true_positive + a.true_negative) / n;
  const double p_yes =
      ((a.true_positive + a.false_positive) / n) * ((a.true_positive + a.false_negative) / n);
  const double p_no =
      ((a.true_negative + a.false_negative) / n) * ((a.true_negative + a.false_positive) / n);
  const double pe = p_yes + p_no;
  a.accuracy = po;
  a.kappa = pe < 1.0 ? (po - pe) / (1.0 - pe) : 1.0;
  return a;
}

}  // namespace lprnet::preprocess
