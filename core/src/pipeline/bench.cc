#include "lprnet/pipeline/bench.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/blocks.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/baselines.h"

namespace lprnet::pipeline {
namespace {

using nlohmann::json;

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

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

const std::vector<std::string>& BenchMethods() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n = {"default", "paper", "lprnet-alone", "fmr", "pointnetlk"};
    for (const auto& b : solve::BaselineNames()) n.push_back(b);
    return n;
  }();
  return names;
}

RegisterSettings MethodSettings(const std::string& m) {
  RegisterSettings s;
  if (m == "default") return s;
  s.coarse = "off";
  s.refine_with_ground = false;
  s.height_shift = false;
  if (m == "paper" || m == "lprnet-alone" || m == "fmr" || m == "pointnetlk") {
    s.learned = true;
    s.refine = m != "lprnet-alone";
    if (m == "fmr" || m == "pointnetlk") s.method = m;  // with their own model (RunBench)
    return s;
  }
  if (std::find(solve::BaselineNames().begin(), solve::BaselineNames().end(), m) ==
      solve::BaselineNames().end()) {
    throw std::invalid_argument("unknown method '" + m + "'");
  }
  s.method = m;
  s.crop_to_overlap = m != "fpfh-ransac";  // a global method needs no overlap to start from
  return s;
}

json RunBench(const BenchOptions& o, const model::Model& default_model) {
  if (o.methods.empty()) throw std::invalid_argument("no methods to benchmark");
  std::map<std::string, model::Model> variants;
  for (const auto& m : o.methods) {
    MethodSettings(m);  // fail before any work
    if (m == "fmr" || m == "pointnetlk") {
      if (o.models_root.empty())
        throw std::invalid_argument("method " + m + " needs BenchOptions::models_root");
      variants.emplace(m, model::Model::Load(o.models_root + "/" + m + "/1"));
    }
  }
  const auto model_of = [&](const std::string& m) -> const model::Model& {
    const auto it = variants.find(m);
    return it == variants.end() ? default_model : it->second;
  };
  json out = {{"protocol", o.protocol}, {"seed", o.seed}};
  json runs = json::array(), rows = json::array();
  if (o.protocol == "cross") {
    const cloud::PointCloud src =
        io::ReadCloud(o.data_dir + "/cross_source/AOI-DigitalSurfaceModel.tif");
    const cloud::PointCloud dst = io::ReadCloud(o.data_dir + "/cross_source/pc.las");
    const cloud::Bounds b = dst.ComputeBounds();
    const double mx = 0.5 * (b.min.x() + b.max.x()), my = 0.5 * (b.min.y() + b.max.y());
    int done = 0;
    for (const auto& m : o.methods) {
      RegisterResult r;
      std::string error;
      try {
        r = Register(src, dst, model_of(m), MethodSettings(m));
      } catch (const std::exception& e) {
        error = e.what();  // reported as the delivered pose (identity)
      }
      cloud::PointCloud moved = src;
      cloud::TransformInPlace(moved, r.transform);
      moved.crs = dst.crs;
      const eval::NnStats nn = eval::NearestNeighbourRmse(moved, dst, 1.0);
      // The paper's Tables III / IV: per region (the four quadrants of the LiDAR's box).
      json regions = json::array();
      const char* names[4] = {"SW", "SE", "NW", "NE"};
      for (int q = 0; q < 4; ++q) {
        auto inside = [&](const Eigen::Vector3d& p) {
          return ((p.x() >= mx) == ((q & 1) != 0)) && ((p.y() >= my) == ((q & 2) != 0));
        };
        cloud::PointCloud a, t;
        for (const auto& p : moved.xyz)
          if (inside(p)) a.xyz.push_back(p);
        for (const auto& p : dst.xyz)
          if (inside(p)) t.xyz.push_back(p);
        const bool ok = !a.empty() && !t.empty();
        regions.push_back(
            {{"region", names[q]},
             {"nn_rmse", ok ? Number(eval::NearestNeighbourRmse(a, t, 1.0).rmse) : json(nullptr)},
             {"dsm_diff", ok ? Number(eval::DsmDifference(a, t, 1.0)) : json(nullptr)}});
      }
      rows.push_back({{"method", m},
                      {"within_1m", nn.inlier_fraction},
                      {"nn_rmse", nn.rmse},
                      {"dsm_diff", Number(eval::DsmDifference(moved, dst, 1.0))},
                      {"ms", r.ms},
                      {"regions", regions}});
      if (!error.empty()) rows.back()["error"] = error;
      if (o.progress) o.progress(++done, static_cast<int>(o.methods.size()));
    }
    out["pairs"] = 1;
    out["cross"] = rows;
    out["methods"] = json::array();
    out["runs"] = runs;
    return out;
  }
  if (o.protocol != "paper" && o.protocol != "hetero" && o.protocol != "scene")
    throw std::invalid_argument("protocol must be paper, hetero, scene or cross");
  if (o.pairs < 1) throw std::invalid_argument("pairs must be positive");
  const bool scenes = o.protocol == "scene";
  std::vector<cloud::PointCloud> clouds;
  for (const char* f :
       scenes ? std::vector<const char*>{}
              : std::vector<const char*>{"lidar/autzen_trim.las", "cross_source/pc.las",
                                         "lidar/Haus29_ID04_FWF_V13_amp.las"}) {
    cloud::PointCloud c = io::ReadCloud(o.data_dir + "/" + f);
    preprocess::ToMetres(c);
    c.crs = cloud::Crs{};  // simulated pairs share one frame
    clouds.push_back(std::move(c));
  }
  struct Acc {
    std::vector<double> rre, rte, ms;
    std::vector<Eigen::Matrix4d> est, gt;
    std::vector<Eigen::Vector3d> pivots;
    int strict = 0, loose = 0;
  };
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
      sim::Scene scene = sim::MakeScene(ss);
      p.source = std::move(scene.photo);
      p.target = std::move(scene.lidar);
      p.gt = scene.gt;
    } else {
      const cloud::PointCloud tile =
          BenchTile(clouds[static_cast<std::size_t>(k) % clouds.size()], 100 + k, 3000);
      p = o.protocol == "paper" ? sim::SimulatePaper(tile, seed) : sim::SimulateHetero(tile, seed);
    }
    const Eigen::Vector3d pivot = cloud::Centroid(p.source);
    for (std::size_t m = 0; m < o.methods.size(); ++m) {
      Eigen::Matrix4d est = Eigen::Matrix4d::Identity();
      double ms = 0;
      std::string error;
      try {
        RegisterSettings rs = MethodSettings(o.methods[m]);
        rs.cancel = o.cancel;
        const RegisterResult r = Register(p.source, p.target, model_of(o.methods[m]), rs);
        est = o.methods[m] == "lprnet-alone" ? r.transform_learned : r.transform;
        ms = r.ms;
      } catch (const Cancelled&) {
        throw;
      } catch (const std::exception& e) {
        error = e.what();  // a failure counts as the identity, never as a skip
      }
      const double rre = eval::RotationErrorDeg(est, p.gt),
                   rte = eval::TranslationErrorM(est, p.gt, pivot);
      Acc& a = acc[m];
      a.rre.push_back(rre);
      a.rte.push_back(rte);
      a.ms.push_back(ms);
      a.est.push_back(est);
      a.gt.push_back(p.gt);
      a.pivots.push_back(pivot);
      a.strict += eval::Success(rre, rte, true);
      a.loose += eval::Success(rre, rte, false);
      json run = {{"pair", k},      {"seed", seed}, {"method", o.methods[m]},
                  {"rre_deg", rre}, {"rte_m", rte}, {"ms", ms}};
      if (!error.empty()) run["error"] = error;
      runs.push_back(run);
      if (o.progress) o.progress(++done, total);
    }
  }
  for (std::size_t m = 0; m < o.methods.size(); ++m) {
    const Acc& a = acc[m];
    const double n = static_cast<double>(a.rre.size());
    rows.push_back({{"method", o.methods[m]},
                    {"pairs", a.rre.size()},
                    {"strict", a.strict / n},
                    {"loose", a.loose / n},
                    {"median_rre_deg", Median(a.rre)},
                    {"median_rte_m", Median(a.rte)},
                    {"rmse_t", eval::RmseT(a.est, a.gt, a.pivots)},
                    {"median_ms", Median(a.ms)}});
  }
  out["pairs"] = o.pairs;
  out["methods"] = rows;
  out["runs"] = runs;
  return out;
}

std::string BenchMarkdown(const json& r) {
  std::string md = "# lprnet bench: " + r.value("protocol", std::string()) + "\n\n";
  char line[512];
  if (r.contains("cross")) {
    md +=
        "| method | within 1 m | NN-RMSE (1 m cap) | DSM difference | ms | per region NN-RMSE / "
        "DSM difference |\n|---|---|---|---|---|---|\n";
    for (const auto& row : r["cross"]) {
      std::string regions;
      for (const auto& g : row["regions"]) {
        char cell[96];
        std::snprintf(cell, sizeof cell, "%s %.3f / %.3f ", g["region"].get<std::string>().c_str(),
                      g["nn_rmse"].is_number() ? g["nn_rmse"].get<double>() : NAN,
                      g["dsm_diff"].is_number() ? g["dsm_diff"].get<double>() : NAN);
        regions += cell;
      }
      std::snprintf(line, sizeof line, "| %s | %.1f %% | %.3f | %.3f | %.0f | %s|\n",
                    row["method"].get<std::string>().c_str(), 100 * row["within_1m"].get<double>(),
                    row["nn_rmse"].get<double>(),
                    row["dsm_diff"].is_number() ? row["dsm_diff"].get<double>() : NAN,
                    row["ms"].get<double>(), regions.c_str());
      md += line;
    }
    return md;
  }
  md +=
      "| method | pairs | strict | loose | median RRE (°) | median RTE (m) | RMSE-T | median ms "
      "|\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& row : r["methods"]) {
    std::snprintf(line, sizeof line,
                  "| %s | %d | %.0f %% | %.0f %% | %.3f | %.3f | %.3f | %.0f |\n",
                  row["method"].get<std::string>().c_str(), row["pairs"].get<int>(),
                  100 * row["strict"].get<double>(), 100 * row["loose"].get<double>(),
                  row["median_rre_deg"].get<double>(), row["median_rte_m"].get<double>(),
                  row["rmse_t"].get<double>(), row["median_ms"].get<double>());
    md += line;
  }
  return md;
}

void WriteBenchChart(const json& r, const std::string& path) {
  const bool cross = r.contains("cross");
  const json& rows = cross ? r["cross"] : r["methods"];
  const int bar = 40, gap = 20, height = 220, n = static_cast<int>(rows.size());
  const int width = std::max(1, n) * (bar + gap) + gap;
  std::vector<uint8_t> rgb(static_cast<std::size_t>(width) * height * 3, 255);
  for (int k = 0; k < n; ++k) {
    // Strict success (dark) over loose (light); for cross, the share within 1 m.
    const double top = cross ? rows[k]["within_1m"].get<double>() : rows[k]["loose"].get<double>();
    const double low = cross ? top : rows[k]["strict"].get<double>();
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
