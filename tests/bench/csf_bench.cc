// Cloth Simulation Filter: speed on 1 M points over 200 x 200 m at a 0.5 m cloth, and label
// quality against classified real data. Prints a Markdown table.
// Run: build/tests/bench/lprnet_csf_bench [DATA_DIR]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "lprnet/io/formats.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/sim/scene.h"

namespace {

using lprnet::preprocess::BinaryAgreement;
using lprnet::preprocess::ClothSimulationFilter;
using lprnet::preprocess::CompareLabels;
using lprnet::preprocess::CsfResult;

struct Timed {
  CsfResult result;
  double median_ms;
};

Timed Run(const lprnet::cloud::PointCloud& c, int repeats) {
  std::vector<double> ms;
  Timed t;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    t.result = ClothSimulationFilter(c);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
  }
  std::sort(ms.begin(), ms.end());
  t.median_ms = ms[ms.size() / 2];
  return t;
}

void Row(const char* name, const lprnet::cloud::PointCloud& c, int repeats) {
  const Timed t = Run(c, repeats);
  std::vector<uint8_t> reference(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) reference[i] = c.classification[i] == 2;
  const BinaryAgreement a = CompareLabels(t.result.ground, reference);
  std::printf("| %s | %zu | %zu | %d | %.0f | %.3f | %.3f |\n", name, c.size(), t.result.particles,
              t.result.iterations, t.median_ms, a.accuracy, a.kappa);
}

}  // namespace

int main(int argc, char** argv) {
  const std::string data = argc > 1 ? argv[1] : "tests/data";
  std::printf("| cloud | points | particles | iterations | ms (median) | accuracy | kappa |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  lprnet::sim::SceneSettings s;
  s.size_m = 200;
  s.lidar_points = 1'000'000;
  s.canopy_penetration = 0;
  s.buildings = 20;
  s.trees = 120;
  s.make_photo = false;
  Row("scene 200 m, 1 M points", lprnet::sim::MakeScene(s).lidar, 5);
  for (const char* f : {"lidar/autzen_trim.las", "lidar/warsaw_small.las"}) {
    Row(f, lprnet::io::ReadCloud(data + "/" + f), 3);
  }
  return 0;
}
