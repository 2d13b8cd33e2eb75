// Nearest-neighbour queries and ICP on a 60 m generated tile: the internal nanoflann tree
// (through solve::ShareWithin) against PCL's KdTreeFLANN, which it replaced, and one quick and
// one full point-to-plane ICP. Google Benchmark; run: build/tests/bench/lprnet_icp_bench
#include <benchmark/benchmark.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "lprnet/cloud/transform.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/icp.h"

namespace {

using namespace lprnet;

struct Tile {
  cloud::PointCloud source, target;  // 1 m voxels, as the coarse verification sees them
  Eigen::Matrix4d motion;
};

const Tile& SharedTile() {
  static const Tile t = [] {
    sim::SceneSettings s;
    s.seed = 4;
    s.size_m = 60;
    const sim::Scene scene = sim::MakeScene(s);
    Tile tile;
    tile.source = preprocess::VoxelDownsample(scene.photo, 1.0);
    tile.target = preprocess::VoxelDownsample(scene.lidar, 1.0);
    tile.motion = scene.gt;
    return tile;
  }();
  return t;
}

// One query per source point (items = queries).
void BM_NearestNanoflann(benchmark::State& state) {
  const Tile& t = SharedTile();
  const solve::IcpTarget prepared(t.target);
  for (auto _ : state) {
    benchmark::DoNotOptimize(solve::ShareWithin(t.source, prepared, t.motion, 0.5, 1 << 30));
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(t.source.size()));
}

void BM_NearestPclFlann(benchmark::State& state) {
  const Tile& t = SharedTile();
  const Eigen::Vector3d o = cloud::Centroid(t.target);
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const auto& p : t.target.xyz) {
    const Eigen::Vector3d d = p - o;
    cloud->push_back(pcl::PointXYZ(float(d.x()), float(d.y()), float(d.z())));
  }
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  pcl::Indices index(1);
  std::vector<float> squared(1);
  for (auto _ : state) {
    std::size_t near = 0;
    for (const auto& p : t.source.xyz) {
      const Eigen::Vector3d q =
          t.motion.topLeftCorner<3, 3>() * p + t.motion.topRightCorner<3, 1>() - o;
      tree.nearestKSearch(pcl::PointXYZ(float(q.x()), float(q.y()), float(q.z())), 1, index,
                          squared);
      near += squared[0] <= 0.25f;
    }
    benchmark::DoNotOptimize(near);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(t.source.size()));
}

// The coarse verification's quick ICP (gates 8..1 m, <= 5 000 points, patience 3) and the
// chain's full schedule, from the identity.
void BM_Icp(benchmark::State& state) {
  const Tile& t = SharedTile();
  const solve::IcpTarget prepared(t.target);
  solve::IcpSettings s;
  if (state.range(0) == 0) s = pipeline::VerifySettings{}.Quick(s);
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        solve::RefineIcp(t.source, prepared, Eigen::Matrix4d::Identity(), s).iterations);
  }
}

}  // namespace

BENCHMARK(BM_NearestNanoflann)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NearestPclFlann)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Icp)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
