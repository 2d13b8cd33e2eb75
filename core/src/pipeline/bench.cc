#include "lprnet/pipeline/bench.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/blocks.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/side.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"

namespace lprnet::pipeline {
namespace {

// Points a bench tile is cut with (fewer only where the cloud holds no such 60 m square).
constexpr std::size_t kBenchTilePoints = 3000;

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

cloud::PointCloud BenchTile(const cloud::PointCloud& c, uint64_t seed, std::size_t min_points) {
  const cloud::Bounds b = c.ComputeBounds();
  for (uint64_t k = 0;; ++k) {
    const uint64_t h = (seed * 2654435761ULL + k * 40503ULL) % 1000003ULL;
    const double fx = (h % 1000) / 1000.0, fy = (h / 1000 % 1000) / 1000.0;
    const double cx = b.min.x() + 30 + fx * std::max(0.0, b.max.x() - b.min.x() - 60);
    const double cy = b.min.y() + 30 + fy * std::max(0.0, b.max.y() - b.min.y() - 60);
    const std::vector<std::size_t> idx = model::PointsInSquare(c, cx, cy, 60);
    if (idx.size() >= min_points || k > 50) return preprocess::Subset(c, idx);
  }
}

std::vector<std::string> BenchCloudFiles(const std::string& data_dir) {
  std::vector<std::string> files;
  for (const char* f :
       {"lidar/autzen_trim.las", "cross_source/pc.las", "lidar/Haus29_ID04_FWF_V13_amp.las"})
    files.push_back(data_dir + "/" + f);
  return files;
}

std::vector<cloud::PointCloud> BenchClouds(const std::vector<std::string>& files) {
  std::vector<cloud::PointCloud> clouds;
  for (const std::string& f : files) {
    cloud::PointCloud c = io::ReadCloud(f);
    preprocess::ToMetres(c);
    c.crs = cloud::Crs{};
    clouds.push_back(std::move(c));
  }
  return clouds;
}

std::vector<cloud::PointCloud> BenchClouds(const std::string& data_dir) {
  return BenchClouds(BenchCloudFiles(data_dir));
}

const std::vector<std::string>& BenchMethods() {
  static const std::vector<std::string> names = {"start",
                                                 "default",
                                                 "default+surface",
                                                 "default+dsm",
                                                 "default-dsm",
                                                 "default+learned",
                                                 "learned",
                                                 "learned+coarse",
                                                 "paper",
                                                 "lprnet-alone",
                                                 "our-icp",
                                                 "fmr",
                                                 "pointnetlk",
                                                 "icp",
                                                 "icp-plane",
                                                 "gicp",
                                                 "ndt",
                                                 "fpfh-ransac",
                                                 "robust-icp"};
  return names;
}

RegisterSettings MethodSettings(const std::string& m) {
  RegisterSettings s;
  if (m == "default" || m == "start") return s;  // start: not registered (bench only)
  if (m == "default+surface") {                  // the target's upper surface (0.5 m cells)
    s.target_surface_m = 0.5;
    return s;
  }
  if (m == "default+dsm") {  // heights matched against the target's DSM after ICP
    s.surface_match = SurfaceMatch::kOn;
    return s;
  }
  if (m == "default-dsm") {  // never
    s.surface_match = SurfaceMatch::kOff;
    return s;
  }
  if (m == "default+learned") {
    s.learned = true;
    return s;
  }
  if (m == "learned") {  // the learned solve in place of the coarse stage, then the default's
    s.learned = true;    // refinement (ground pass, height matching)
    s.coarse = CoarseMode::kOff;
    return s;
  }
  if (m == "learned+coarse") {  // the same, with the coarse search when it is not good
    s.learned = true;
    s.coarse = CoarseMode::kFallback;
    return s;
  }
  // The comparison chains below are the published ones: no height matching.
  s.surface_match = SurfaceMatch::kOff;
  s.coarse = CoarseMode::kOff;
  s.refine_with_ground = false;
  if (m == "our-icp") return s;
  if (m == "paper" || m == "lprnet-alone") {
    s.learned = true;
    s.refine = m == "paper";
    return s;
  }
  if (std::find(BenchMethods().begin(), BenchMethods().end(), m) == BenchMethods().end())
    throw std::invalid_argument("unknown bench method '" + m + "'");
  s.method = ParseMethod(m);
  s.learned = IsLearnedVariant(s.method);
  // A global method needs no overlap to start from.
  s.crop_to_overlap = s.method != Method::kFpfhRansac;
  return s;
}

namespace {

// A bench pair as `lprnet simulate` writes one (clouds in metres, the truth source -> target).
void WritePair(const sim::SimulatedPair& p, const std::string& root, int k) {
  char name[32];
  std::snprintf(name, sizeof name, "pair_%03d", k);
  const std::filesystem::path dir = std::filesystem::path(root) / name;
  std::filesystem::create_directories(dir);
  io::WriteCloud((dir / "source.las").string(), p.source);
  io::WriteCloud((dir / "target.las").string(), p.target);
  sim::WriteTransform((dir / "gt.txt").string(), p.gt);
}

// The learned solver of each method that needs one, asked for before any work.
std::vector<std::shared_ptr<const solve::LearnedSolver>> Solvers(const BenchOptions& o) {
  std::vector<std::shared_ptr<const solve::LearnedSolver>> out;
  for (const auto& m : o.methods) {
    const RegisterSettings s = MethodSettings(m);  // fails on an unknown method
    if (!s.learned) {
      out.emplace_back();
      continue;
    }
    if (!o.solver)
      throw std::invalid_argument("method " + m + " needs a model (BenchOptions::solver)");
    out.push_back(o.solver(s.method));
  }
  return out;
}

BenchResult RunCross(const BenchOptions& o,
                     const std::vector<std::shared_ptr<const solve::LearnedSolver>>& solvers) {
  BenchResult out;
  out.protocol = o.protocol;
  out.seed = o.seed;
  out.pairs = 1;
  const preprocess::PairRead sides = preprocess::ReadPair(
      o.cross_source.empty()
          ? std::vector<std::string>{o.data_dir + "/cross_source/AOI-DigitalSurfaceModel.tif"}
          : o.cross_source,
      o.cross_target.empty() ? std::vector<std::string>{o.data_dir + "/cross_source/pc.las"}
                             : o.cross_target,
      false);
  out.cross_source = sides.source.files;
  out.cross_target = sides.target.files;
  const cloud::PointCloud& src = sides.source.cloud;
  const cloud::PointCloud& dst = sides.target.cloud;
  const cloud::Bounds b = dst.ComputeBounds();
  const double mx = 0.5 * (b.min.x() + b.max.x()), my = 0.5 * (b.min.y() + b.max.y());
  for (std::size_t m = 0; m < o.methods.size(); ++m) {
    RegisterResult r;
    CrossRow& row = out.cross.emplace_back();
    row.method = o.methods[m];
    if (o.methods[m] != "start") {  // start: the clouds as delivered
      try {
        RegisterSettings rs = MethodSettings(o.methods[m]);
        rs.cancel = o.cancel;
        r = Register(src, dst, rs, solvers[m].get());
      } catch (const Cancelled&) {
        throw;
      } catch (const std::exception& e) {
        row.error = e.what();  // reported as the delivered pose (identity)
      }
    }
    RegisterSettings measure;  // scored as delivered when one side has no CRS
    measure.unify.force = true;
    cloud::PointCloud moved = SourceInTargetCrs(src, dst, measure);
    cloud::TransformInPlace(moved, r.transform);
    moved.crs = dst.crs;
    const eval::NnStats nn = eval::NearestNeighbourRmse(moved, dst, 1.0);
    row.within_1m = nn.inlier_fraction;
    row.nn_rmse = nn.rmse;
    row.dsm_diff = eval::DsmDifference(moved, dst, 1.0);
    row.ms = r.ms;
    const char* names[4] = {"SW", "SE", "NW", "NE"};
    for (int q = 0; q < 4; ++q) {
      const auto inside = [&](const Eigen::Vector3d& p) {
        return ((p.x() >= mx) == ((q & 1) != 0)) && ((p.y() >= my) == ((q & 2) != 0));
      };
      cloud::PointCloud a, t;
      for (const auto& p : moved.xyz)
        if (inside(p)) a.xyz.push_back(p);
      for (const auto& p : dst.xyz)
        if (inside(p)) t.xyz.push_back(p);
      const bool ok = !a.empty() && !t.empty();
      row.regions.push_back({names[q], ok ? eval::NearestNeighbourRmse(a, t, 1.0).rmse : NAN,
                             ok ? eval::DsmDifference(a, t, 1.0) : NAN});
    }
    if (o.progress) o.progress(static_cast<int>(m) + 1, static_cast<int>(o.methods.size()));
  }
  return out;
}

// Accumulates one method's runs.
struct Acc {
  std::vector<double> rre, rte, ms, scale;
  std::vector<Eigen::Matrix4d> est, gt;
  std::vector<Eigen::Vector3d> pivots;
  int strict = 0, loose = 0;
};

}  // namespace

BenchResult RunBench(const BenchOptions& o) {
  if (o.methods.empty()) throw std::invalid_argument("no methods to benchmark");
  if (o.protocol != "paper" && o.protocol != "hetero" && o.protocol != "surface" &&
      o.protocol != "scene" && o.protocol != "cross")
    throw std::invalid_argument("protocol must be paper, hetero, surface, scene or cross");
  if (o.pairs < 1) throw std::invalid_argument("pairs must be positive");
  if (!o.clouds.empty() && (o.protocol == "scene" || o.protocol == "cross")) {
    throw std::invalid_argument(
        "the clouds to cut pairs from (--clouds) are for the paper, hetero and surface "
        "protocols");
  }
  if (!o.pairs_out.empty() && o.protocol == "cross")
    throw std::invalid_argument("--pairs-out writes simulated pairs; cross has the shipped one");
  const auto solvers = Solvers(o);
  if (o.protocol == "cross") return RunCross(o, solvers);
  BenchResult out;
  out.protocol = o.protocol;
  out.seed = o.seed;
  out.pairs = o.pairs;
  out.max_rotation_deg = o.max_rotation_deg;
  out.max_scale_ppm = o.max_scale_ppm;
  out.max_translation_m = o.max_translation_m;
  const bool scenes = o.protocol == "scene";
  if (!scenes) out.clouds = o.clouds.empty() ? BenchCloudFiles(o.data_dir) : o.clouds;
  const std::vector<cloud::PointCloud> clouds =
      scenes ? std::vector<cloud::PointCloud>{} : BenchClouds(out.clouds);
  for (std::size_t i = 0; i < clouds.size(); ++i) {
    if (clouds[i].size() < kBenchTilePoints) {
      throw std::invalid_argument(out.clouds[i] + ": " + std::to_string(clouds[i].size()) +
                                  " points; a bench tile needs at least " +
                                  std::to_string(kBenchTilePoints));
    }
  }
  std::vector<Acc> acc(o.methods.size());
  const int total = o.pairs * static_cast<int>(o.methods.size());
  int done = 0;
  for (int k = 0; k < o.pairs; ++k) {
    const uint64_t seed = o.seed + static_cast<uint64_t>(k);
    sim::SimulatedPair p;
    if (scenes) {
      // The project's own LiDAR / photogrammetry scenes (no outside data).
      sim::SceneSettings ss;
      ss.seed = seed;
      ss.size_m = o.scene_size_m;
      ss.misalignment.max_scale_ppm = o.max_scale_ppm;
      sim::Scene scene = sim::MakeScene(ss);
      p.source = std::move(scene.photo);
      p.target = std::move(scene.lidar);
      p.gt = scene.gt;
    } else {
      const cloud::PointCloud tile =
          BenchTile(clouds[static_cast<std::size_t>(k) % clouds.size()], 100 + k, kBenchTilePoints);
      const sim::Misalignment range{o.max_rotation_deg, o.max_translation_m, o.max_scale_ppm};
      sim::PaperProtocol paper;
      sim::HeteroProtocol hetero;
      sim::SurfaceProtocol surface;
      paper.misalignment = hetero.misalignment = surface.misalignment = range;
      p = o.protocol == "paper"    ? sim::SimulatePaper(tile, seed, paper)
          : o.protocol == "hetero" ? sim::SimulateHetero(tile, seed, hetero)
                                   : sim::SimulateSurface(tile, seed, surface);
    }
    if (!o.pairs_out.empty()) WritePair(p, o.pairs_out, k);
    const Eigen::Vector3d pivot = cloud::Centroid(p.source);
    for (std::size_t m = 0; m < o.methods.size(); ++m) {
      BenchRun& run = out.runs.emplace_back();
      run.pair = k;
      run.seed = seed;
      run.method = o.methods[m];
      Eigen::Matrix4d est = Eigen::Matrix4d::Identity();
      // "start" scores the misalignment as simulated: what every method starts from.
      if (o.methods[m] != "start") {
        try {
          RegisterSettings rs = MethodSettings(o.methods[m]);
          rs.cancel = o.cancel;
          rs.transform = o.transform;
          rs.learned_with_ground = o.learned_with_ground;
          const RegisterResult r = Register(p.source, p.target, rs, solvers[m].get());
          est = o.methods[m] == "lprnet-alone" ? r.transform_learned : r.transform;
          run.ms = r.ms;
          for (const auto& [stage, ms] : r.stage_ms) {
            if (stage == "solve") run.solve_ms = ms;
          }
          run.tiles = static_cast<int>(r.tiles.size());
          run.verdict = VerdictName(r.quality.verdict);
        } catch (const Cancelled&) {
          throw;
        } catch (const std::exception& e) {
          run.error = e.what();  // a failure counts as the identity, never as a skip
        }
      }
      run.rre_deg = eval::RotationErrorDeg(est, p.gt);
      run.rte_m = eval::TranslationErrorM(est, p.gt, pivot);
      const Eigen::Vector3d off =
          (est - p.gt).topLeftCorner<3, 3>() * pivot + (est - p.gt).topRightCorner<3, 1>();
      run.rte_horizontal_m = off.head<2>().norm();
      run.rte_vertical_m = std::abs(off.z());
      run.scale_ppm = (eval::ScaleOf(est) - 1) * 1e6;
      run.true_scale_ppm = (eval::ScaleOf(p.gt) - 1) * 1e6;
      run.scale_error_ppm = std::abs(run.scale_ppm - run.true_scale_ppm);
      Acc& a = acc[m];
      a.scale.push_back(run.scale_error_ppm);
      a.rre.push_back(run.rre_deg);
      a.rte.push_back(run.rte_m);
      a.ms.push_back(run.ms);
      a.est.push_back(est);
      a.gt.push_back(p.gt);
      a.pivots.push_back(pivot);
      a.strict += eval::Success(run.rre_deg, run.rte_m, true);
      a.loose += eval::Success(run.rre_deg, run.rte_m, false);
      if (o.progress) o.progress(++done, total);
    }
  }
  for (std::size_t m = 0; m < o.methods.size(); ++m) {
    const Acc& a = acc[m];
    const double n = static_cast<double>(a.rre.size());
    BenchRow& row = out.methods.emplace_back();
    row.method = o.methods[m];
    row.pairs = static_cast<int>(a.rre.size());
    row.strict = a.strict / n;
    row.loose = a.loose / n;
    row.median_rre_deg = Median(a.rre);
    row.median_rte_m = Median(a.rte);
    row.rmse_t = eval::RmseT(a.est, a.gt, a.pivots);
    row.median_ms = Median(a.ms);
    row.median_scale_error_ppm = Median(a.scale);
  }
  return out;
}

std::string BenchMarkdown(const BenchResult& r) {
  std::string md = "# lprnet bench: " + r.protocol + "\n\n";
  if (r.protocol != "cross" && r.protocol != "scene" &&
      (r.max_rotation_deg != 30 || r.max_translation_m != 2)) {
    char range[96];
    std::snprintf(range, sizeof(range), "Misalignment up to %g deg and %g m.\n\n",
                  r.max_rotation_deg, r.max_translation_m);
    md += range;
  }
  const bool scaled = r.max_scale_ppm > 0 && r.protocol != "cross";
  if (scaled) {
    char text[96];
    std::snprintf(text, sizeof(text), "Source scale error up to %g ppm.\n\n", r.max_scale_ppm);
    md += text;
  }
  char line[512];
  if (r.protocol == "cross") {
    md +=
        "| method | within 1 m | NN-RMSE (1 m cap) | DSM difference | ms | per region NN-RMSE / "
        "DSM difference |\n|---|---|---|---|---|---|\n";
    for (const auto& row : r.cross) {
      std::string regions;
      for (const auto& g : row.regions) {
        char cell[96];
        std::snprintf(cell, sizeof cell, "%s %.3f / %.3f ", g.region.c_str(), g.nn_rmse,
                      g.dsm_diff);
        regions += cell;
      }
      // A method that failed is scored as delivered; its row says so, and why.
      const std::string name =
          row.error.empty() ? row.method
                            : row.method + " (failed, scored as delivered: " + row.error + ")";
      std::snprintf(line, sizeof line, "| %s | %.1f %% | %.3f | %.3f | %.0f | %s|\n", name.c_str(),
                    100 * row.within_1m, row.nn_rmse, row.dsm_diff, row.ms, regions.c_str());
      md += line;
    }
    return md;
  }
  md +=
      "| method | pairs | strict | loose | median RRE (°) | median RTE (m) | RMSE-T | median ms "
      "|";
  md += scaled ? " median scale error (ppm) |\n|---|---|---|---|---|---|---|---|---|\n"
               : "\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& row : r.methods) {
    std::snprintf(line, sizeof line, "| %s | %d | %.0f %% | %.0f %% | %.3f | %.3f | %.3f | %.0f |",
                  row.method.c_str(), row.pairs, 100 * row.strict, 100 * row.loose,
                  row.median_rre_deg, row.median_rte_m, row.rmse_t, row.median_ms);
    md += line;
    if (scaled) {
      std::snprintf(line, sizeof line, " %.0f |", row.median_scale_error_ppm);
      md += line;
    }
    md += "\n";
  }
  return md;
}

void WriteBenchChart(const BenchResult& r, const std::string& path) {
  const bool cross = r.protocol == "cross";
  const int n = static_cast<int>(cross ? r.cross.size() : r.methods.size());
  const int bar = 40, gap = 20, height = 220;
  const int width = std::max(1, n) * (bar + gap) + gap;
  std::vector<uint8_t> rgb(static_cast<std::size_t>(width) * height * 3, 255);
  for (int k = 0; k < n; ++k) {
    // Strict success (dark) over loose (light); for cross, the share within 1 m.
    const auto i = static_cast<std::size_t>(k);
    const double top = cross ? r.cross[i].within_1m : r.methods[i].loose;
    const double low = cross ? top : r.methods[i].strict;
    const int x0 = gap + k * (bar + gap);
    for (int y = 0; y < height - 10; ++y) {
      const double level = 1.0 - static_cast<double>(y) / (height - 10);
      uint8_t c[3] = {255, 255, 255};
      if (level <= low) {
        c[0] = 30, c[1] = 90, c[2] = 170;
      } else if (level <= top) {
        c[0] = 150, c[1] = 190, c[2] = 230;
      }
      for (int x = x0; x < x0 + bar; ++x)
        std::copy(c, c + 3, &rgb[(static_cast<std::size_t>(y) * width + x) * 3]);
    }
  }
  for (int x = 0; x < width; ++x)  // the axis
    for (int y = height - 10; y < height - 8; ++y)
      std::fill_n(&rgb[(static_cast<std::size_t>(y) * width + x) * 3], 3, 0);
  eval::WriteRgbPng(path, width, height, rgb);
}

}  // namespace lprnet::pipeline
