// The voxel grid and outlier filter written here against PCL's, which they replaced (PCL's
// VoxelGrid and StatisticalOutlierRemoval are the oracle). Its own binary: linking PCL costs
// every process ~0.2 s of loading.
#include <gtest/gtest.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/io/formats.h"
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

cloud::PointCloud SceneAtUtm(double size) {
  sim::SceneSettings s;
  s.seed = 11;
  s.size_m = size;
  return sim::MakeScene(s).lidar;
}

void ExpectVoxelsOfPcl(const cloud::PointCloud& c, const std::vector<double>& leaves) {
  const Eigen::Vector3d o = cloud::Centroid(c);
  for (double leaf : leaves) {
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

TEST(PclOracle, VoxelGridMatchesPclCellForCell) {
  ExpectVoxelsOfPcl(SceneAtUtm(60), {0.5, 1.0, 2.0});
}

// Above 200 000 points the grid runs on every core and radix-sorts its keys: still PCL's cells
// in PCL's order.
TEST(PclOracle, AVoxelGridOnEveryCoreMatchesPclCellForCell) {
  const cloud::PointCloud c = SceneAtUtm(160);
  ASSERT_GT(c.size(), 200000u);
  ExpectVoxelsOfPcl(c, {0.25, 1.0});
}

TEST(PclOracle, OutlierMaskMatchesPcl) {
  cloud::PointCloud c = SceneAtUtm(60);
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

// lprnet's PCD reader against PCL's writer and reader, which it replaced: every point and
// attribute of files PCL writes in all three encodings, with mixed field types and NaN points.
TEST(PclOracle, PcdReaderReadsWhatPclWritesAsPclReadsIt) {
  pcl::PointCloud<pcl::PointXYZRGBL> c;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-50, 50);
  for (int i = 0; i < 3000; ++i) {
    pcl::PointXYZRGBL p;
    p.x = u(rng);
    p.y = u(rng);
    p.z = i % 97 == 0 ? std::nanf("") : u(rng);  // missing points of an unorganised cloud
    p.r = static_cast<uint8_t>(i);
    p.g = static_cast<uint8_t>(i * 7);
    p.b = static_cast<uint8_t>(i * 13);
    p.label = static_cast<uint32_t>(i % 300);  // above 255: clamped to a class byte
    c.push_back(p);
  }
  c.is_dense = false;
  const std::string dir =
      std::filesystem::temp_directory_path() / ("lprnet-pcd-oracle-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  pcl::PCDWriter writer;
  for (int encoding = 0; encoding < 3; ++encoding) {
    const std::string path = dir + "/c" + std::to_string(encoding) + ".pcd";
    if (encoding == 0) writer.writeASCII(path, c);
    if (encoding == 1) writer.writeBinary(path, c);
    if (encoding == 2) writer.writeBinaryCompressed(path, c);
    pcl::PointCloud<pcl::PointXYZRGBL> back;
    ASSERT_EQ(pcl::io::loadPCDFile(path, back), 0);
    const cloud::PointCloud ours = io::ReadPcd(path);
    ASSERT_EQ(ours.rgb.size(), ours.size());
    ASSERT_EQ(ours.classification.size(), ours.size());
    std::size_t k = 0;
    for (const auto& p : back) {
      if (!std::isfinite(p.z)) continue;
      ASSERT_LT(k, ours.size());
      // ASCII keeps 8 significant digits; binary is exact.
      const double tol = encoding == 0 ? 1e-5 * 50 : 0;
      EXPECT_NEAR(ours.xyz[k].x(), p.x, tol) << encoding << " point " << k;
      EXPECT_NEAR(ours.xyz[k].y(), p.y, tol) << encoding;
      EXPECT_NEAR(ours.xyz[k].z(), p.z, tol) << encoding;
      EXPECT_EQ(ours.rgb[k][0], p.r * 257) << encoding;
      EXPECT_EQ(ours.rgb[k][1], p.g * 257) << encoding;
      EXPECT_EQ(ours.rgb[k][2], p.b * 257) << encoding;
      EXPECT_EQ(ours.classification[k], std::min<uint32_t>(p.label, 255)) << encoding;
      ++k;
    }
    EXPECT_EQ(k, ours.size()) << encoding;
    EXPECT_EQ(ours.size(), 3000u - 31u);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace lprnet::preprocess
