// Piecewise against rigid registration on generated blocks that bend (issue 13): a bowl of
// --doming metres and a heading drift of --drift degrees per km, beside the same block unbent.
// Prints a Markdown table per block: the median |DSM difference| (1 m max-z cells) overall and
// in the worst cell, the error of the registered photogrammetry against the scene's truth
// (the deformation and the misalignment undone), and the time; the "truth" row is the DSM
// figure of the perfectly registered source, the floor that noise and blur leave. The "mean-z"
// columns take the photogrammetry's cells by their mean height (what the report uses for a
// surface-model source), the others by their highest point; the LiDAR's are always the highest.
// Run: build/tests/bench/lprnet_piecewise_bench [--edge M] [--cell M] [--doming M] [--drift D]
//      [--seed N] [--density PULSES_PER_M2] [--photo-density SAMPLES_PER_M2]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "lprnet/cloud/transform.h"
#include "lprnet/pipeline/piecewise.h"
#include "lprnet/sim/scene.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace pl = lprnet::pipeline;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Where a photogrammetry point truly belongs: the misalignment undone (gt), then the bend
// (Deform is near the identity, so a few fixed-point steps invert it to well below 1 mm).
Eigen::Vector3d Truth(const Eigen::Vector3d& p, const Eigen::Matrix4d& gt,
                      const lprnet::sim::SceneSettings& s) {
  const Eigen::Vector3d x = gt.topLeftCorner<3, 3>() * p + gt.topRightCorner<3, 1>();
  Eigen::Vector3d q = x;
  for (int i = 0; i < 8; ++i) q -= lprnet::sim::Deform(q, s) - x;
  return q;
}

struct Row {
  std::string name;
  pl::DsmSummary dsm;
  double median_h = 0, median_v = 0, p95 = 0, seconds = 0;
  pl::DsmSummary mean;  // the source's cells by mean height
};

double Worst(const pl::DsmSummary& d) {
  double worst = 0;
  for (double v : d.cell_median_abs_m)
    if (std::isfinite(v)) worst = std::max(worst, v);
  return worst;
}

void Print(const Row& r) {
  const double worst = Worst(r.dsm);
  if (r.name == "truth") {
    std::printf("| %s | %.3f | %.3f | 0 | 0 | 0 | - | %.3f | %.3f |\n", r.name.c_str(),
                r.dsm.median_abs_m, worst, r.mean.median_abs_m, Worst(r.mean));
    return;
  }
  std::printf("| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.1f | %.3f | %.3f |\n", r.name.c_str(),
              r.dsm.median_abs_m, worst, r.median_h, r.median_v, r.p95, r.seconds,
              r.mean.median_abs_m, Worst(r.mean));
}

// Errors of a registered source against the truth (every 10th point).
void Score(const lprnet::cloud::PointCloud& moved, const std::vector<Eigen::Vector3d>& truth,
           Row* row) {
  std::vector<double> h, v, all;
  for (std::size_t i = 0; i < moved.size(); i += 10) {
    const Eigen::Vector3d d = moved.xyz[i] - truth[i];
    h.push_back(d.head<2>().norm());
    v.push_back(std::abs(d.z()));
    all.push_back(d.norm());
  }
  row->median_h = Quantile(h, 0.5);
  row->median_v = Quantile(v, 0.5);
  row->p95 = Quantile(all, 0.95);
}

void Block(lprnet::sim::SceneSettings s, double cell) {
  std::fprintf(stderr, "generating %.0f m block (doming %.2f m, drift %.2f deg/km)...\n", s.size_m,
               s.doming_m, s.drift_deg_per_km);
  const lprnet::sim::Scene scene = lprnet::sim::MakeScene(s);
  std::vector<Eigen::Vector3d> truth(scene.photo.size());
  for (std::size_t i = 0; i < truth.size(); ++i) truth[i] = Truth(scene.photo.xyz[i], scene.gt, s);
  std::printf(
      "\n%.0f m block, seed %llu, doming %.2f m, drift %.2f deg/km, cells of %.0f m: %zu LiDAR + "
      "%zu photogrammetry points\n\n",
      s.size_m, static_cast<unsigned long long>(s.seed), s.doming_m, s.drift_deg_per_km, cell,
      scene.lidar.size(), scene.photo.size());
  std::printf(
      "| registration | median abs DSM diff m | worst cell m | median error horizontal m | "
      "median error vertical m | 95th pct error m | s | mean-z source: median m | mean-z source: "
      "worst cell m |\n|---|---|---|---|---|---|---|---|---|\n");
  const pl::RegisterSettings chain;
  auto t = Clock::now();
  const pl::PiecewiseResult pieces =
      pl::RegisterPiecewise(scene.photo, scene.lidar, pl::PiecewiseSettings::From(chain, cell));
  const double piecewise_s = Seconds(t);
  t = Clock::now();
  const pl::RegisterResult rigid = pl::Register(scene.photo, scene.lidar, chain);
  Row r{"rigid (lprnet register)", {}, 0, 0, 0, Seconds(t), {}};
  lprnet::cloud::PointCloud moved = scene.photo;
  lprnet::cloud::TransformInPlace(moved, rigid.transform);
  r.dsm = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units);
  Score(moved, truth, &r);
  r.mean = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units, 1.0,
                            lprnet::eval::DsmCells::kMean);
  Print(r);
  Row g{"whole-block stage of --piecewise", {}, 0, 0, 0, 0, {}};
  moved = pl::WarpSource(scene.photo, scene.lidar, pl::RigidOf(pieces), chain);
  g.dsm = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units);
  Score(moved, truth, &g);
  g.mean = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units, 1.0,
                            lprnet::eval::DsmCells::kMean);
  Print(g);
  Row p{"--piecewise " + std::to_string(static_cast<int>(cell)), {}, 0, 0, 0, piecewise_s, {}};
  moved = pl::WarpSource(scene.photo, scene.lidar, pieces, chain);
  p.dsm = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units);
  Score(moved, truth, &p);
  p.mean = pl::SummariseDsm(moved, scene.lidar, pieces.grid, pieces.units, 1.0,
                            lprnet::eval::DsmCells::kMean);
  Print(p);
  Row f{"truth", {}, 0, 0, 0, 0, {}};
  lprnet::cloud::PointCloud exact = scene.photo;
  exact.xyz = truth;
  f.dsm = pl::SummariseDsm(exact, scene.lidar, pieces.grid, pieces.units);
  f.mean = pl::SummariseDsm(exact, scene.lidar, pieces.grid, pieces.units, 1.0,
                            lprnet::eval::DsmCells::kMean);
  Print(f);
  std::printf("\ncells: %d solved, %d rejected, %d empty\n", pieces.solved, pieces.rejected,
              pieces.empty);
}

}  // namespace

int main(int argc, char** argv) {
  lprnet::sim::SceneSettings s;
  s.seed = 7;
  s.size_m = 1000;
  double cell = 200, doming = 0.5, drift = 0.3;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    const double v = std::atof(argv[i + 1]);
    if (k == "--edge")
      s.size_m = v;
    else if (k == "--cell")
      cell = v;
    else if (k == "--doming")
      doming = v;
    else if (k == "--drift")
      drift = v;
    else if (k == "--seed")
      s.seed = static_cast<uint64_t>(v);
    else if (k == "--density")
      s.lidar_density = v;
    else if (k == "--photo-density")
      s.photo_density = v;
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (!(s.size_m >= 100 && s.size_m <= 4000) || !(cell > 0)) {
    std::fprintf(stderr, "--edge 100..4000 m and a positive --cell\n");
    return 2;
  }
  const double area = (s.size_m / 500) * (s.size_m / 500);  // issue 13's 500 m block: 60, 600
  s.buildings = static_cast<int>(60 * area + 0.5);
  s.trees = static_cast<int>(600 * area + 0.5);
  s.doming_m = doming;
  s.drift_deg_per_km = drift;
  Block(s, cell);
  s.doming_m = s.drift_deg_per_km = 0;
  Block(s, cell);
  return 0;
}
