// The voxel grid and outlier filter written here against PCL's, which they replaced (PCL's
// VoxelGrid and StatisticalOutlierRemoval are the oracle). Its own binary: linking PCL costs
// every process ~0.2 s of loading.
#include <gtest/gtest.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>

#include "lprnet/cloud/transform.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/sim/scene.h"

namespace lprnet::preprocess {
namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr Centred(const cloud::PointCloud& c, const Eigen::Vector3d& o) {
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const auto& p : c.xyz) {
    const Eigen::Vector3f d = (p - o).cast<float>();
    out->push_back(pcl::PointXYZ(d.x(), d.y(), d.z()));
  }
  return out;
}

cloud::PointCloud SceneAtUtm() {
  sim::SceneSettings s;
  s.seed = 11;
  s.size_m = 60;
  return sim::MakeScene(s).lidar;
}

TEST(PclOracle, VoxelGridMatchesPclCellForCell) {
  const cloud::PointCloud c = SceneAtUtm();
  const Eigen::Vector3d o = cloud::Centroid(c);
  for (double leaf : {0.5, 1.0, 2.0}) {
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(Centred(c, o));
    grid.setLeafSize(float(leaf), float(leaf), float(leaf));
    pcl::PointCloud<pcl::PointXYZ> expected;
    grid.filter(expected);
    const cloud::PointCloud ours = VoxelDownsample(c, leaf);
    ASSERT_EQ(ours.size(), expected.size()) << leaf;
    for (std::size_t i = 0; i < ours.size(); ++i) {
      const Eigen::Vector3d e = o + expected[i].getVector3fMap().cast<double>();
      ASSERT_LT((ours.xyz[i] - e).norm(), 1e-4) << "leaf " << leaf << " cell " << i;
    }
  }
}

TEST(PclOracle, OutlierMaskMatchesPcl) {
  cloud::PointCloud c = SceneAtUtm();
  for (int k = 0; k < 40; ++k) c.xyz[static_cast<std::size_t>(k) * 97].z() += 30;  // birds
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(Centred(c, cloud::Centroid(c)));
  sor.setMeanK(8);
  sor.setStddevMulThresh(2.0);
  pcl::Indices inliers;
  sor.filter(inliers);
  std::vector<bool> expected(c.size(), false);
  for (auto i : inliers) expected[static_cast<std::size_t>(i)] = true;
  const std::vector<bool> ours = StatisticalInlierMask(c, 8, 2.0);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < c.size(); ++i) differ += ours[i] != expected[i];
  // Ties at the threshold may fall either way in float32; nothing else may differ.
  EXPECT_LE(differ, c.size() / 10000 + 1);
  for (int k = 0; k < 40; ++k) EXPECT_FALSE(ours[static_cast<std::size_t>(k) * 97]);
}

}  // namespace
}  // namespace lprnet::preprocess
