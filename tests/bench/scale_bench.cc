// Registration cost against block size: generated scenes of growing edge (buildings and trees
// scaled with the area, as in issue 13), written as LAS, then read and registered end to end with
// the default chain. Prints a Markdown table: points, read time, every stage, total, seconds per
// million input points, peak RSS and the error against the scene's truth.
// Run: build/tests/bench/lprnet_scale_bench [EDGE_M ...]   (default 250 500 1000)
// Sizes run in the order given; peak RSS is the process's high-water mark so far, so give them
// in ascending order (each row then shows its own size's peak).
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double PeakRssGb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1e6;  // kilobytes on Linux
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> edges;
  for (int i = 1; i < argc; ++i) edges.push_back(std::atof(argv[i]));
  if (edges.empty()) edges = {250, 500, 1000};
  const std::vector<std::string> stages = {"unify",  "coarse", "verify",        "crop",
                                           "ground", "refine", "surface_match", "quality"};
  std::printf("| edge | LiDAR + photo points | read s |");
  for (const auto& s : stages) std::printf(" %s s |", s.c_str());
  std::printf(
      " total s | s per M points | peak RSS GB | RRE deg | RTE m | strict |\n|---|---|---|");
  for (std::size_t i = 0; i < stages.size(); ++i) std::printf("---|");
  std::printf("---|---|---|---|---|---|\n");
  const fs::path dir = fs::temp_directory_path() / ("lprnet_scale_" + std::to_string(getpid()));
  for (double edge : edges) {
    if (!(edge >= 50 && edge <= 4000)) {
      std::fprintf(stderr, "edge %.0f m: give 50..4000 m\n", edge);
      return 2;
    }
    lprnet::sim::SceneSettings s;
    s.seed = 7;
    s.size_m = edge;
    const double area = (edge / 500) * (edge / 500);  // issue 13's 500 m block: 60 and 600
    s.buildings = static_cast<int>(60 * area + 0.5);
    s.trees = static_cast<int>(600 * area + 0.5);
    fs::create_directories(dir);
    Eigen::Matrix4d gt;
    {
      const lprnet::sim::Scene scene = lprnet::sim::MakeScene(s);
      lprnet::io::WriteCloud((dir / "lidar.las").string(), scene.lidar);
      lprnet::io::WriteCloud((dir / "photo.las").string(), scene.photo);
      gt = scene.gt;
    }
    const auto start = Clock::now();
    const lprnet::cloud::PointCloud photo = lprnet::io::ReadCloud((dir / "photo.las").string());
    const lprnet::cloud::PointCloud lidar = lprnet::io::ReadCloud((dir / "lidar.las").string());
    const double read_s = Seconds(start);
    const lprnet::pipeline::RegisterResult r = lprnet::pipeline::Register(photo, lidar);
    const double total_s = Seconds(start);
    std::map<std::string, double> ms(r.stage_ms.begin(), r.stage_ms.end());
    const double rre = lprnet::eval::RotationErrorDeg(r.transform, gt);
    const double rte =
        lprnet::eval::TranslationErrorM(r.transform, gt, lprnet::cloud::Centroid(photo));
    const double mpts = (photo.size() + lidar.size()) / 1e6;
    std::printf("| %.0f m | %.2f M + %.2f M | %.1f |", edge, lidar.size() / 1e6, photo.size() / 1e6,
                read_s);
    for (const auto& st : stages) std::printf(" %.1f |", ms.count(st) ? ms[st] / 1000 : 0.0);
    std::printf(" %.1f | %.2f | %.2f | %.3f | %.3f | %s |\n", total_s, total_s / mpts, PeakRssGb(),
                rre, rte, lprnet::eval::Success(rre, rte, true) ? "yes" : "no");
    std::fflush(stdout);
    fs::remove_all(dir);
  }
  return 0;
}
