// Registration accuracy on simulated pairs from real LiDAR (paper and hetero protocols):
// strict / loose success, median RRE / RTE, RMSE-T and time, for the learned solve alone and
// with refinement. Prints Markdown. Run from the repository root:
//   build/tests/bench/lprnet_register_bench [PAIRS_PER_PROTOCOL] [DATA_DIR]
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/blocks.h"
#include "lprnet/model/model.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"

using namespace lprnet;

namespace {

struct Score {
  std::vector<double> rre, rte, ms;
  std::vector<Eigen::Matrix4d> est, gt;
  std::vector<Eigen::Vector3d> pivots;
  int strict = 0, loose = 0;
  void Add(const Eigen::Matrix4d& e, const Eigen::Matrix4d& g, const Eigen::Vector3d& p, double t) {
    const double a = eval::RotationErrorDeg(e, g), b = eval::TranslationErrorM(e, g, p);
    rre.push_back(a);
    rte.push_back(b);
    ms.push_back(t);
    est.push_back(e);
    gt.push_back(g);
    pivots.push_back(p);
    strict += eval::Success(a, b, true);
    loose += eval::Success(a, b, false);
  }
  static double Median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
  }
  void Print(const char* name) const {
    const double n = static_cast<double>(rre.size());
    std::printf("| %s | %zu | %.0f %% | %.0f %% | %.3f | %.3f | %.3f | %.0f |\n", name, rre.size(),
                100 * strict / n, 100 * loose / n, Median(rre), Median(rte),
                eval::RmseT(est, gt, pivots), Median(ms));
  }
};

}  // namespace

int main(int argc, char** argv) {
  const int pairs = argc > 1 ? std::atoi(argv[1]) : 20;
  const std::string data = argc > 2 ? argv[2] : "tests/data";
  const model::Model model = model::Model::Load("models/default/1");
  std::vector<cloud::PointCloud> clouds;
  for (const char* f :
       {"lidar/autzen_trim.las", "cross_source/pc.las", "lidar/Haus29_ID04_FWF_V13_amp.las"}) {
    cloud::PointCloud c = io::ReadCloud(data + "/" + f);
    preprocess::ToMetres(c);
    c.crs = cloud::Crs{};  // simulated pairs share one frame; no CRS work needed
    clouds.push_back(std::move(c));
  }
  std::printf(
      "| protocol / chain | pairs | strict | loose | median RRE (°) | median RTE (m) | RMSE-T | "
      "median ms |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  // Chains: name, coarse, learned, ICP with ground. The first also yields "LPRnet alone".
  struct Chain {
    const char* name;
    const char* coarse;
    bool learned, with_ground;
    const char* method = "lprnet";
    bool height = false;          // the height-raster shift after ICP
    bool point_to_point = false;  // ICP on point distances (the default until 2026-12-13)
    bool verify = true;           // coarse candidates verified by a quick ICP
  };
  // "baselines" as the third argument compares the classical methods instead.
  const bool baselines = argc > 3 && std::string(argv[3]) == "baselines";
  const bool only_default = argc > 3 && std::string(argv[3]) == "default";
  const std::vector<Chain> chains =
      baselines ? std::vector<Chain>{
                      {"default (coarse + ICP, ICP with ground)", "auto", false, true},
                      {"PCL ICP point-to-point", "off", false, false, "icp"},
                      {"PCL ICP point-to-plane", "off", false, false, "icp-plane"},
                      {"PCL GICP", "off", false, false, "gicp"},
                      {"PCL NDT", "off", false, false, "ndt"},
                      {"FPFH + RANSAC + ICP", "off", false, false, "fpfh-ransac"},
                      {"Fast Robust ICP", "off", false, false, "robust-icp"},
                  }
                : only_default
                ? std::vector<Chain>{{"default", "auto", false, true}}
                : std::vector<Chain>{
                      {"LPRnet + ICP (the paper's chain)", "off", true, false},
                      {"ICP only", "off", false, false},
                      {"coarse + ICP", "auto", false, false},
                      {"coarse + ICP, then ICP with ground (default)", "auto", false, true},
                      {"default + height shift", "auto", false, true, "lprnet", true},
                      {"default, coarse peak unverified", "auto", false, true, "lprnet", false,
                       false, false},
                      {"previous default (point-to-point ICP, height shift, unverified)", "auto",
                       false, true, "lprnet", true, true, false},
                      {"coarse + LPRnet + ICP, ICP with ground", "auto", true, true},
                  };

  for (const char* protocol : {"paper", "hetero"}) {
    // LPRNET_BENCH_PROTOCOL=paper|hetero runs one protocol only (for quicker experiments).
    if (const char* only = std::getenv("LPRNET_BENCH_PROTOCOL"))
      if (std::string(only) != protocol) continue;
    Score alone;  // the learned solve's own result, when the first chain has one
    std::vector<Score> scores(chains.size());
    for (int k = 0; k < pairs; ++k) {
      // LPRNET_BENCH_ONLY=3,13,18 runs those pairs only (the same seeds as in a full run).
      if (const char* only = std::getenv("LPRNET_BENCH_ONLY")) {
        const std::string list = std::string(",") + only + ",";
        if (list.find("," + std::to_string(k) + ",") == std::string::npos) continue;
      }
      const cloud::PointCloud tile =
          pipeline::BenchTile(clouds[static_cast<std::size_t>(k) % clouds.size()], 100 + k, 3000);
      const sim::SimulatedPair p = std::string(protocol) == "paper"
                                       ? sim::SimulatePaper(tile, 1000 + k)
                                       : sim::SimulateHetero(tile, 1000 + k);
      const Eigen::Vector3d pivot = cloud::Centroid(p.source);
      for (std::size_t c = 0; c < chains.size(); ++c) {
        pipeline::RegisterSettings s;
        s.coarse = chains[c].coarse;
        s.learned = chains[c].learned;
        s.refine_with_ground = chains[c].with_ground;
        s.method = chains[c].method;
        s.height_shift = chains[c].height;
        s.icp.point_to_plane = !chains[c].point_to_point;
        s.coarse_verify = chains[c].verify;
        // Tuning knobs for experiments (the defaults are what the table reports).
        if (const char* v = std::getenv("LPRNET_ICP_MIN_UPDATE")) s.icp.min_update_m = std::atof(v);
        if (const char* v = std::getenv("LPRNET_ICP_ITERATIONS"))
          s.icp.iterations_per_stage = std::atoi(v);
        if (const char* v = std::getenv("LPRNET_ICP_TRIM")) s.icp.trim = std::atof(v);
        if (const char* v = std::getenv("LPRNET_HEIGHT_SHIFT")) s.height_shift = std::atoi(v) != 0;
        if (const char* v = std::getenv("LPRNET_HEIGHT_REACH")) s.height_reach_m = std::atof(v);
        if (const char* v = std::getenv("LPRNET_HEIGHT_ROUNDS"))
          s.height_shift_rounds = std::atoi(v);
        if (const char* v = std::getenv("LPRNET_ICP_GATES")) {
          s.icp.max_distance_m.clear();
          for (const char* g = v; *g; ++g)
            if (g == v || g[-1] == ',') s.icp.max_distance_m.push_back(std::atof(g));
        }
        if (const char* v = std::getenv("LPRNET_ICP_PLANE")) s.icp.point_to_plane = std::atoi(v);
        try {
          const pipeline::RegisterResult r = pipeline::Register(p.source, p.target, model, s);
          scores[c].Add(r.transform, p.gt, pivot, r.ms);
          if (std::getenv("LPRNET_BENCH_VERBOSE")) {
            const Eigen::Vector3d miss = (r.transform * pivot.homogeneous()).head<3>() -
                                         (p.gt * pivot.homogeneous()).head<3>();
            const Eigen::Vector3d axis =
                Eigen::AngleAxisd(Eigen::Matrix3d(r.transform.topLeftCorner<3, 3>() *
                                                  p.gt.topLeftCorner<3, 3>().transpose()))
                    .axis();
            std::fprintf(
                stderr,
                "%s %d %s: truth %.1f deg (tilt %.1f yaw %.1f); coarse %s score %.2f -> %.1f deg; "
                "final %.2f "
                "deg %.2f m (error at the centroid %+.2f %+.2f %+.2f m, axis %+.2f %+.2f %+.2f)\n",
                protocol, k, chains[c].name,
                eval::RotationErrorDeg(Eigen::Matrix4d::Identity(), p.gt),
                std::acos(std::min(1.0, p.gt(2, 2))) * 180 / 3.14159265358979,
                std::atan2(p.gt(1, 0), p.gt(0, 0)) * 180 / 3.14159265358979,
                r.coarse_applied ? "kept" : "dropped", r.coarse_score,
                eval::RotationErrorDeg(r.transform_coarse, p.gt),
                eval::RotationErrorDeg(r.transform, p.gt),
                eval::TranslationErrorM(r.transform, p.gt, pivot), miss.x(), miss.y(), miss.z(),
                axis.x(), axis.y(), axis.z());
          }
          if (std::getenv("LPRNET_BENCH_VERBOSE")) {
            for (const auto& [stage, ms] : r.stage_ms)
              std::fprintf(stderr, "  %s %.0f ms", stage.c_str(), ms);
            std::fprintf(stderr, "\n");
          }
          if (c == 0) alone.Add(r.transform_learned, p.gt, pivot, r.ms);
        } catch (const std::exception& e) {
          // A failed registration counts as a failure (identity), not a skip.
          std::fprintf(stderr, "pair %d (%s, %s): %s\n", k, protocol, chains[c].name, e.what());
          scores[c].Add(Eigen::Matrix4d::Identity(), p.gt, pivot, 0);
          if (c == 0) alone.Add(Eigen::Matrix4d::Identity(), p.gt, pivot, 0);
        }
      }
    }
    const std::string name = protocol;
    if (!baselines && !only_default) alone.Print((name + ": LPRnet alone").c_str());
    for (std::size_t c = 0; c < chains.size(); ++c)
      scores[c].Print((name + ": " + chains[c].name).c_str());
  }
  return 0;
}
