#include "lprnet/solve/coarse.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>
#include <unordered_map>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <unsupported/Eigen/FFT>

#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/raster.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::solve {
namespace {

constexpr double kPi = 3.14159265358979323846;
// The largest raster / FFT the search builds (4096 x 4096 cells: the target's raster plus the
// source's rotation diagonal, so a square block up to ~3.4 km at 2 m cells); beyond it the
// clouds are refused, never wrapped or overflowed.
constexpr double kMaxCells = 16777216.0;

// Dominant surface normal: PCA normals of 3 m voxels, oriented upwards, then the mean of those
// within 30 deg of the estimate (mode seeking; walls and noise drop out).
Eigen::Vector3d DominantNormal(const std::vector<Eigen::Vector3d>& pts) {
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    int n = 0;
  };
  std::unordered_map<int64_t, Acc> voxels;
  const double v = 3.0;
  for (const auto& p : pts) {
    const int64_t key = (static_cast<int64_t>(std::floor(p.x() / v)) & 0x1fffff) |
                        ((static_cast<int64_t>(std::floor(p.y() / v)) & 0x1fffff) << 21) |
                        ((static_cast<int64_t>(std::floor(p.z() / v)) & 0x1fffff) << 42);
    Acc& a = voxels[key];
    a.sum += p;
    a.outer += p * p.transpose();
    ++a.n;
  }
  std::vector<Eigen::Vector3d> normals;
  for (const auto& [key, a] : voxels) {
    if (a.n < 8) continue;
    const Eigen::Vector3d mean = a.sum / a.n;
    const Eigen::Matrix3d cov = a.outer / a.n - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    if (es.eigenvalues()(1) < 1e-6) continue;  // a line, not a surface
    Eigen::Vector3d n = es.eigenvectors().col(0);
    if (n.z() < 0) n = -n;
    normals.push_back(n);
  }
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  for (int round = 0; round < 4; ++round) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (const auto& n : normals) {
      if (n.dot(up) > std::cos(30 * kPi / 180)) sum += n;
    }
    if (sum.norm() < 1e-9) break;
    up = sum.normalized();
  }
  return up;
}

// A max-z raster whose origin is the points' lowest corner.
using Grid = cloud::MaxZGrid;

Grid Rasterize(const std::vector<Eigen::Vector3d>& pts, double cell) {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const auto& p : pts) {
    x0 = std::min(x0, p.x());
    y0 = std::min(y0, p.y());
    x1 = std::max(x1, p.x());
    y1 = std::max(y1, p.y());
  }
  Grid g = cloud::GridFrame(x0, y0, x1, y1, cell, kMaxCells);
  cloud::RasterizeMaxZ(pts, &g);
  return g;
}

// Height above the local minimum (a separable min filter), zero-mean over the filled cells,
// zero where empty: what is correlated.
std::vector<float> Feature(const Grid& g, int radius) {
  const std::size_t n = g.z.size();
  std::vector<double> tmp(n), lo(n);
  const double inf = std::numeric_limits<double>::infinity();
  for (int j = 0; j < g.height; ++j) {
    for (int i = 0; i < g.width; ++i) {
      double m = inf;
      for (int k = std::max(0, i - radius); k <= std::min(g.width - 1, i + radius); ++k) {
        const double z = g.z[static_cast<std::size_t>(j) * g.width + k];
        if (z < m) m = z;
      }
      tmp[static_cast<std::size_t>(j) * g.width + i] = m;
    }
  }
  for (int j = 0; j < g.height; ++j) {
    for (int i = 0; i < g.width; ++i) {
      double m = inf;
      for (int k = std::max(0, j - radius); k <= std::min(g.height - 1, j + radius); ++k) {
        m = std::min(m, tmp[static_cast<std::size_t>(k) * g.width + i]);
      }
      lo[static_cast<std::size_t>(j) * g.width + i] = m;
    }
  }
  std::vector<float> f(n, 0.0f);
  double sum = 0;
  std::size_t filled = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (std::isnan(g.z[k]) || !std::isfinite(lo[k])) continue;
    f[k] = static_cast<float>(g.z[k] - lo[k]);
    sum += f[k];
    ++filled;
  }
  const float mean = filled ? static_cast<float>(sum / filled) : 0.0f;
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isnan(g.z[k]) && std::isfinite(lo[k])) f[k] -= mean;
  }
  return f;
}

using Spectrum = std::vector<std::complex<float>>;

// 2D FFT of a w x h image zero-padded into W x H (rows, then columns).
Spectrum Fft2(const std::vector<float>& img, int w, int h, int W, int H, bool inverse,
              const Spectrum* input = nullptr) {
  Eigen::FFT<float> fft;
  Spectrum data(static_cast<std::size_t>(W) * H);
  if (input) {
    data = *input;
  } else {
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i)
        data[static_cast<std::size_t>(j) * W + i] = img[static_cast<std::size_t>(j) * w + i];
  }
  std::vector<std::complex<float>> in(std::max(W, H)), out(std::max(W, H));
  for (int j = 0; j < H; ++j) {
    in.assign(data.begin() + static_cast<std::ptrdiff_t>(j) * W,
              data.begin() + static_cast<std::ptrdiff_t>(j + 1) * W);
    if (inverse)
      fft.inv(out, in);
    else
      fft.fwd(out, in);
    std::copy(out.begin(), out.begin() + W, data.begin() + static_cast<std::ptrdiff_t>(j) * W);
  }
  in.resize(H);
  for (int i = 0; i < W; ++i) {
    for (int j = 0; j < H; ++j) in[j] = data[static_cast<std::size_t>(j) * W + i];
    if (inverse)
      fft.inv(out, in);
    else
      fft.fwd(out, in);
    for (int j = 0; j < H; ++j) data[static_cast<std::size_t>(j) * W + i] = out[j];
  }
  return data;
}

int NextPow2(int n) {
  int p = 1;
  while (p < n) p <<= 1;
  return p;
}

Eigen::Matrix3d RotationBetween(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  return Eigen::Quaterniond::FromTwoVectors(from, to).toRotationMatrix();
}

// One raster level of the search: the target's feature raster at `cell` and, for the FFT sweep,
// its spectrum padded to hold the source raster of any yaw.
struct Level {
  double cell = 0;
  int radius = 1;
  Grid gt;
  std::vector<float> ft;
  double norm_t = 0;
  int W = 0, H = 0;
  Spectrum Ft;
};

struct Candidate {
  double score = -1, yaw = 0;
  Eigen::Vector2d shift = Eigen::Vector2d::Zero();
};

double SquaredNorm(const std::vector<float>& f) {
  double n = 0;
  for (float v : f) n += double(v) * v;
  return n;
}

Level MakeLevel(const std::vector<Eigen::Vector3d>& dst, double cell, double window_m, double reach,
                bool spectrum) {
  Level l;
  l.cell = cell;
  l.gt = Rasterize(dst, cell);
  l.radius = std::max(1, static_cast<int>(std::lround(window_m / (2 * cell))));
  l.ft = Feature(l.gt, l.radius);
  l.norm_t = SquaredNorm(l.ft);
  const double side_cells = 2 * reach / cell + 2;
  if (!((l.gt.width + side_cells) * (l.gt.height + side_cells) <= kMaxCells)) {
    throw std::invalid_argument("the clouds span too large an area for the coarse search at " +
                                std::to_string(cell) + " m cells");
  }
  const int side = static_cast<int>(side_cells);
  l.W = NextPow2(l.gt.width + side);
  l.H = NextPow2(l.gt.height + side);
  if (spectrum) l.Ft = Fft2(l.ft, l.gt.width, l.gt.height, l.W, l.H, false);
  return l;
}

// The source rotated by `yaw` about the vertical, rasterised at the level's cell.
Grid RotatedRaster(const std::vector<Eigen::Vector3d>& src, double yaw_deg, double cell) {
  const Eigen::Matrix3d rz =
      Eigen::AngleAxisd(yaw_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<Eigen::Vector3d> rotated(src.size());
  for (std::size_t i = 0; i < src.size(); ++i) rotated[i] = rz * src[i];
  return Rasterize(rotated, cell);
}

// Best shift of the yaw over every overlap, by FFT cross-correlation.
Candidate SweepYaw(const Level& l, const std::vector<Eigen::Vector3d>& src, double yaw) {
  const Grid gs = RotatedRaster(src, yaw, l.cell);
  const std::vector<float> fs = Feature(gs, l.radius);
  const double norm_s = SquaredNorm(fs);
  Spectrum prod = Fft2(fs, gs.width, gs.height, l.W, l.H, false);
  for (std::size_t k = 0; k < prod.size(); ++k) prod[k] = l.Ft[k] * std::conj(prod[k]);
  const Spectrum corr = Fft2({}, 0, 0, l.W, l.H, true, &prod);
  // C(d) = sum_p ft(p + d) fs(p): source cell p lands on target cell p + d.
  std::size_t best = 0;
  for (std::size_t k = 1; k < corr.size(); ++k)
    if (corr[k].real() > corr[best].real()) best = k;
  int dx = static_cast<int>(best % l.W), dy = static_cast<int>(best / l.W);
  if (dx > l.W / 2) dx -= l.W;
  if (dy > l.H / 2) dy -= l.H;
  Candidate c;
  c.yaw = yaw;
  c.score = corr[best].real() / std::sqrt(std::max(1e-12, norm_s * l.norm_t));
  // Where the source raster's origin lands, in the target's centred frame.
  c.shift = Eigen::Vector2d(l.gt.x0 + dx * l.cell - gs.x0, l.gt.y0 + dy * l.cell - gs.y0);
  return c;
}

// Best shift of the yaw within `reach_cells` of `near` (a shift found on a coarser level), by
// direct correlation: the same C(d) and score as SweepYaw, over a window instead of everything.
Candidate RefineYaw(const Level& l, const std::vector<Eigen::Vector3d>& src, double yaw,
                    const Eigen::Vector2d& near, int reach_cells) {
  const Grid gs = RotatedRaster(src, yaw, l.cell);
  const std::vector<float> fs = Feature(gs, l.radius);
  const double norm_s = SquaredNorm(fs);
  const int cx = static_cast<int>(std::lround((near.x() + gs.x0 - l.gt.x0) / l.cell));
  const int cy = static_cast<int>(std::lround((near.y() + gs.y0 - l.gt.y0) / l.cell));
  Candidate c;
  c.yaw = yaw;
  double best = -std::numeric_limits<double>::infinity();
  int bx = cx, by = cy;
  for (int dy = cy - reach_cells; dy <= cy + reach_cells; ++dy) {
    for (int dx = cx - reach_cells; dx <= cx + reach_cells; ++dx) {
      double sum = 0;
      for (int j = std::max(0, -dy); j < gs.height && j + dy < l.gt.height; ++j) {
        const std::size_t row_s = static_cast<std::size_t>(j) * gs.width;
        const std::size_t row_t = static_cast<std::size_t>(j + dy) * l.gt.width;
        for (int i = std::max(0, -dx); i < gs.width && i + dx < l.gt.width; ++i)
          sum += double(fs[row_s + i]) * l.ft[row_t + i + dx];
      }
      if (sum > best) {
        best = sum;
        bx = dx;
        by = dy;
      }
    }
  }
  c.score = best / std::sqrt(std::max(1e-12, norm_s * l.norm_t));
  c.shift = Eigen::Vector2d(l.gt.x0 + bx * l.cell - gs.x0, l.gt.y0 + by * l.cell - gs.y0);
  return c;
}

// Indices of the local maxima of a circular yaw sweep, best first.
std::vector<std::size_t> Peaks(const std::vector<Candidate>& all) {
  std::vector<std::size_t> peaks;
  for (std::size_t i = 0; i < all.size(); ++i) {
    const double prev = all[(i + all.size() - 1) % all.size()].score;
    const double next = all[(i + 1) % all.size()].score;
    if (all.size() < 3 || (all[i].score >= prev && all[i].score >= next)) peaks.push_back(i);
  }
  std::sort(peaks.begin(), peaks.end(),
            [&](std::size_t a, std::size_t b) { return all[a].score > all[b].score; });
  return peaks;
}

// The highest point of each `cell` square (the order of the cells): a sweep on cells four
// times as large sees nearly every coarse cell's highest point, from as many points as there are
// small cells whatever the density (a 2 km block's sweep rotated 4 M points for each yaw).
std::vector<Eigen::Vector3d> HighestPerCell(const std::vector<Eigen::Vector3d>& pts, double cell) {
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const auto& p : pts) {
    lo = lo.cwiseMin(p.head<2>());
    hi = hi.cwiseMax(p.head<2>());
  }
  const double w = std::floor((hi.x() - lo.x()) / cell) + 1;
  const double h = std::floor((hi.y() - lo.y()) / cell) + 1;
  if (pts.empty() || !(w * h <= static_cast<double>(pts.size()))) return pts;
  const auto width = static_cast<std::size_t>(w);
  constexpr std::size_t kNone = ~std::size_t{0};
  std::vector<std::size_t> top(width * static_cast<std::size_t>(h), kNone);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto k = static_cast<std::size_t>(std::floor((pts[i].y() - lo.y()) / cell)) * width +
                   static_cast<std::size_t>(std::floor((pts[i].x() - lo.x()) / cell));
    if (top[k] == kNone || pts[i].z() > pts[top[k]].z()) top[k] = i;
  }
  std::vector<Eigen::Vector3d> out;
  for (std::size_t k : top)
    if (k != kNone) out.push_back(pts[k]);
  return out;
}

// Above this many padded cells the yaw sweep runs on a coarser raster and only its peaks are
// searched at the requested cell: the sweep's cost then stays bounded as the area grows (a
// 60-100 m tile at 2 m cells is far below it and searched as before).
constexpr double kSweepCells = 256.0 * 256.0;

}  // namespace

CoarseResult CoarseAlign(const cloud::PointCloud& source, const cloud::PointCloud& target,
                         const CoarseSettings& s) {
  if (source.size() < 100 || target.size() < 100)
    throw std::invalid_argument("coarse alignment needs at least 100 points per cloud");
  if (s.cell_m <= 0 || s.yaw_step_deg <= 0) throw std::invalid_argument("bad coarse settings");
  // Everything happens about the centroids, in float64.
  const Eigen::Vector3d cs = cloud::Centroid(source), ct = cloud::Centroid(target);
  std::vector<Eigen::Vector3d> src(source.size()), dst(target.size());
  for (std::size_t i = 0; i < source.size(); ++i) src[i] = source.xyz[i] - cs;
  for (std::size_t i = 0; i < target.size(); ++i) dst[i] = target.xyz[i] - ct;

  CoarseResult r;
  Eigen::Matrix3d level = Eigen::Matrix3d::Identity();
  if (s.level) {
    const Eigen::Vector3d us = DominantNormal(src), ut = DominantNormal(dst);
    level = RotationBetween(us, ut);
    r.tilt_deg = std::acos(std::clamp(us.dot(ut), -1.0, 1.0)) * 180 / kPi;
    for (auto& p : src) p = level * p;
  }
  // The source raster of every yaw fits in a square of its diagonal.
  double reach = 0;
  for (const auto& p : src) reach = std::max(reach, std::hypot(p.x(), p.y()));

  std::vector<double> yaws;
  for (double yaw = -s.yaw_range_deg; yaw <= s.yaw_range_deg - 1e-9 || yaw == -s.yaw_range_deg;
       yaw += s.yaw_step_deg) {
    yaws.push_back(yaw);
    if (s.yaw_range_deg <= 0) break;
  }
  // The requested level, and a coarser one for the sweep when that would be too large.
  Level fine = MakeLevel(dst, s.cell_m, s.window_m, reach, false);
  int factor = 1;
  while (double(fine.W / factor) * (fine.H / factor) > kSweepCells) factor *= 2;
  if (factor == 1) fine.Ft = Fft2(fine.ft, fine.gt.width, fine.gt.height, fine.W, fine.H, false);
  const Level coarse =
      factor == 1 ? Level{} : MakeLevel(dst, s.cell_m * factor, s.window_m, reach, true);
  const Level& sweep = factor == 1 ? fine : coarse;

  // The sweep, yaws in parallel; a cancelled sweep keeps what it finished.
  std::vector<Candidate> swept(yaws.size());
  std::vector<char> done(yaws.size(), 0);
  const std::vector<Eigen::Vector3d> reduced =
      factor > 1 ? HighestPerCell(src, sweep.cell / 4) : std::vector<Eigen::Vector3d>{};
  const std::vector<Eigen::Vector3d>& sweep_src = factor > 1 ? reduced : src;
  cloud::ParallelFor(yaws.size(), cloud::DefaultThreads(), [&](std::size_t i) {
    if (s.cancel && s.cancel->load() && i > 0) return;
    swept[i] = SweepYaw(sweep, sweep_src, yaws[i]);
    done[i] = 1;
  });
  std::vector<Candidate> all;
  for (std::size_t i = 0; i < yaws.size(); ++i)
    if (done[i]) all.push_back(swept[i]);
  if (factor > 1) {
    // The sweep's best peaks down the levels to the requested cell, each searched a few cells
    // around the shift of the level above (a window in cells, so the cost follows the cells);
    // then the yaws beside the best, as the coarse peak may sit a step off.
    constexpr int kWindow = 3;
    std::vector<Level> levels;
    std::vector<std::vector<Eigen::Vector3d>> level_src;  // as the sweep's, per level
    for (int f = factor / 2; f > 1; f /= 2) {
      levels.push_back(MakeLevel(dst, s.cell_m * f, s.window_m, reach, false));
      level_src.push_back(HighestPerCell(src, levels.back().cell / 4));
    }
    std::vector<std::size_t> peaks = Peaks(all);
    peaks.resize(std::min<std::size_t>(peaks.size(), 2 * std::max(1, s.candidates)));
    std::vector<Candidate> refined(peaks.size());
    cloud::ParallelFor(peaks.size(), cloud::DefaultThreads(), [&](std::size_t k) {
      Candidate c = all[peaks[k]];
      for (std::size_t l = 0; l < levels.size(); ++l)
        c = RefineYaw(levels[l], level_src[l], c.yaw, c.shift, kWindow);
      refined[k] = RefineYaw(fine, src, c.yaw, c.shift, kWindow);
    });
    const Candidate top =
        *std::max_element(refined.begin(), refined.end(),
                          [](const auto& a, const auto& b) { return a.score < b.score; });
    for (double side : {-s.yaw_step_deg, s.yaw_step_deg}) {
      if (s.yaw_range_deg <= 0) break;
      refined.push_back(RefineYaw(fine, src, top.yaw + side, top.shift, kWindow + 1));
    }
    std::sort(refined.begin(), refined.end(),
              [](const auto& a, const auto& b) { return a.yaw < b.yaw; });
    all = refined;
  }
  const Grid& gt = fine.gt;
  const auto best = std::max_element(
      all.begin(), all.end(), [](const auto& a, const auto& b) { return a.score < b.score; });
  r.yaw_deg = best->yaw;
  r.score = best->score;
  for (const auto& c : all) {
    double d = std::fabs(c.yaw - best->yaw);
    d = std::min(d, 360 - d);
    if (d >= 20) r.runner_up = std::max(r.runner_up, c.score);
  }
  // A candidate's full transform: its yaw and shift, then the median raw-height difference over
  // the cells both rasters cover.
  const auto full_transform = [&](const Candidate& c) {
    const Eigen::Matrix3d rz =
        Eigen::AngleAxisd(c.yaw * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    std::vector<Eigen::Vector3d> moved(src.size());
    for (std::size_t i = 0; i < src.size(); ++i)
      moved[i] = rz * src[i] + Eigen::Vector3d(c.shift.x(), c.shift.y(), 0);
    std::vector<double> dz;
    const Grid gm = Rasterize(moved, s.cell_m);
    for (int j = 0; j < gm.height; ++j) {
      for (int i = 0; i < gm.width; ++i) {
        const double zs = gm.z[static_cast<std::size_t>(j) * gm.width + i];
        const int ti =
            static_cast<int>(std::floor((gm.x0 + (i + 0.5) * s.cell_m - gt.x0) / s.cell_m));
        const int tj =
            static_cast<int>(std::floor((gm.y0 + (j + 0.5) * s.cell_m - gt.y0) / s.cell_m));
        if (std::isnan(zs) || ti < 0 || tj < 0 || ti >= gt.width || tj >= gt.height) continue;
        const double zt = gt.z[static_cast<std::size_t>(tj) * gt.width + ti];
        if (!std::isnan(zt)) dz.push_back(zt - zs);
      }
    }
    double shift_z = 0;
    if (!dz.empty()) {
      std::nth_element(dz.begin(), dz.begin() + dz.size() / 2, dz.end());
      shift_z = dz[dz.size() / 2];
    }
    // x_t = ct + rot (x_s - cs) + shift.
    const Eigen::Matrix3d rot = rz * level;
    Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
    t.topLeftCorner<3, 3>() = rot;
    t.topRightCorner<3, 1>() = ct + Eigen::Vector3d(c.shift.x(), c.shift.y(), shift_z) - rot * cs;
    return t;
  };
  r.transform = full_transform(*best);
  // Local maxima over the (circular) yaw sweep, best first; the refined peaks are all kept.
  std::vector<std::size_t> peaks;
  if (factor == 1) {
    peaks = Peaks(all);
  } else {
    for (std::size_t i = 0; i < all.size(); ++i) peaks.push_back(i);
    std::sort(peaks.begin(), peaks.end(),
              [&](std::size_t a, std::size_t b) { return all[a].score > all[b].score; });
  }
  for (std::size_t i : peaks) {
    if (static_cast<int>(r.candidates.size()) >= s.candidates) break;
    // The refined list holds the best's neighbouring yaws too: a start a step from a kept one
    // adds nothing for the verification.
    const bool beside_kept =
        std::any_of(r.candidates.begin(), r.candidates.end(), [&](const CoarseCandidate& k) {
          double d = std::fabs(k.yaw_deg - all[i].yaw);
          d = std::min(d, 360 - d);
          return factor > 1 && d < 1.5 * s.yaw_step_deg;
        });
    if (beside_kept) continue;
    CoarseCandidate c;
    c.yaw_deg = all[i].yaw;
    c.score = all[i].score;
    c.transform = &all[i] == &*best ? r.transform : full_transform(all[i]);
    r.candidates.push_back(c);
  }
  return r;
}

}  // namespace lprnet::solve
