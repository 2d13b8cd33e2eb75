#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"
#include "test_util.h"

namespace lprnet::sim {
namespace {

const cloud::PointCloud& Tile() {
  static const cloud::PointCloud tile = [] {
    SceneSettings s;
    s.make_photo = false;
    s.size_m = 60;
    s.lidar_points = 20000;
    return MakeScene(s).lidar;
  }();
  return tile;
}

// Per-axis standard deviation of (gt * source_i - tile[index_i]).
Eigen::Vector3d ResidualSigma(const SimulatedPair& pair, const cloud::PointCloud& tile) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum_sq = Eigen::Vector3d::Zero();
  const Eigen::Matrix3d r = pair.gt.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = pair.gt.topRightCorner<3, 1>();
  for (std::size_t i = 0; i < pair.source.size(); ++i) {
    const Eigen::Vector3d d = r * pair.source.xyz[i] + t - tile.xyz[pair.source_index[i]];
    sum += d;
    sum_sq += d.cwiseProduct(d);
  }
  const double n = static_cast<double>(pair.source.size());
  return (sum_sq / n - (sum / n).cwiseProduct(sum / n)).cwiseSqrt();
}

TEST(Simulation, PaperProtocolStatisticsOverSeeds) {
  const cloud::PointCloud& tile = Tile();
  const Eigen::Vector3d centroid = cloud::Centroid(tile);
  double max_rot = 0, max_shift = 0;
  for (uint64_t seed = 1; seed <= 30; ++seed) {
    const SimulatedPair p = SimulatePaper(tile, seed);
    EXPECT_GE(p.occlusion, 0.2 - 1e-3);
    EXPECT_LE(p.occlusion, 0.5 + 1e-3);
    EXPECT_NEAR(1.0 - static_cast<double>(p.source.size()) / tile.size(), p.occlusion, 1e-9);
    const Eigen::Vector3d sigma = ResidualSigma(p, tile);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(sigma[k], 0.1, 0.01) << "seed " << seed;
    EXPECT_NEAR(eval::RotationErrorDeg(Eigen::Matrix4d::Identity(), p.gt), p.rotation_deg, 1e-6);
    EXPECT_LE(p.rotation_deg, 30.0);
    EXPECT_LE(p.translation_m, 2.0);
    // The rotation pivots on the tile's centroid: the centroid moves by the translation only.
    const Eigen::Matrix4d m = p.gt.inverse();
    const Eigen::Vector3d moved = m.topLeftCorner<3, 3>() * centroid + m.topRightCorner<3, 1>();
    EXPECT_NEAR((moved - centroid).norm(), p.translation_m, 1e-6);
    max_rot = std::max(max_rot, p.rotation_deg);
    max_shift = std::max(max_shift, p.translation_m);
  }
  EXPECT_GT(max_rot, 20.0);  // the range is actually used
  EXPECT_GT(max_shift, 1.3);
}

TEST(Simulation, SeededAndReproducible) {
  const SimulatedPair a = SimulatePaper(Tile(), 7), b = SimulatePaper(Tile(), 7);
  EXPECT_EQ(a.source.xyz, b.source.xyz);
  EXPECT_EQ(a.gt, b.gt);
  EXPECT_NE(SimulatePaper(Tile(), 8).gt, a.gt);
}

TEST(Simulation, HeteroIsPhotogrammetryLike) {
  const cloud::PointCloud& tile = Tile();
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const SimulatedPair p = SimulateHetero(tile, seed);
    EXPECT_LT(p.source.size(), tile.size());
    EXPECT_GT(p.occlusion, 0.05);
    // No ground under canopy: second returns (ground seen through crowns) are not kept.
    std::size_t under_canopy = 0;
    for (std::size_t i : p.source_index) under_canopy += tile.return_number[i] == 2;
    EXPECT_EQ(under_canopy, 0u);
    EXPECT_TRUE(p.source.return_number.empty());
  }
  // Larger vertical than horizontal error, measured on points away from edges and outliers.
  HeteroProtocol clean;
  clean.smooth_weight = 0;
  clean.outlier_fraction = 0;
  const SimulatedPair p = SimulateHetero(tile, 3, clean);
  const Eigen::Vector3d sigma = ResidualSigma(p, tile);
  EXPECT_NEAR(sigma.x(), 0.05, 0.01);
  EXPECT_NEAR(sigma.z(), 0.15, 0.02);
}

// New samples of the top surface: no source point is a LiDAR return, the ground under the
// crowns is not seen, and the gross outliers stay within 5 m below / 10 m above the scene.
TEST(Simulation, SurfaceModelSamplesTheTopSurfaceAnew) {
  const cloud::PointCloud& tile = Tile();
  const cloud::Bounds b = tile.ComputeBounds();
  SurfaceProtocol clean;
  clean.outlier_fraction = 0;
  clean.holes = 0;
  clean.min_sigma_v_m = clean.max_sigma_v_m = 0.001;
  clean.sigma_h_m = 0;
  const SimulatedPair p = SimulateSurface(tile, 4, clean);
  ASSERT_GT(p.source.size(), 1000u);
  cloud::PointCloud back = p.source;
  cloud::TransformInPlace(back, p.gt);
  const eval::NnStats twins = eval::NearestNeighbourRmse(back, tile, 1e-6);
  EXPECT_LT(twins.inlier_fraction, 0.001);  // never a LiDAR return
  // Against the highest return around it a surface point sits close (the 3 x 3 blur lowers it
  // only along edges): nothing under the canopy is reconstructed.
  std::vector<double> depth;
  for (const auto& q : back.xyz) {
    double top = -1e9;
    for (const auto& t : tile.xyz)
      if ((t.head<2>() - q.head<2>()).norm() < 0.5) top = std::max(top, t.z());
    if (top > -1e8) depth.push_back(top - q.z());
  }
  ASSERT_GT(depth.size(), back.size() / 2);
  std::sort(depth.begin(), depth.end());
  EXPECT_LT(depth[depth.size() / 2], 0.3);
  EXPECT_LT(depth[depth.size() * 9 / 10], 3.0);  // edges only
  const SimulatedPair noisy = SimulateSurface(tile, 4);
  cloud::PointCloud moved = noisy.source;
  cloud::TransformInPlace(moved, noisy.gt);
  for (const auto& q : moved.xyz) {
    EXPECT_GE(q.z(), b.min.z() - 5.2);
    EXPECT_LE(q.z(), b.max.z() + 10.2);
  }
  EXPECT_EQ(SimulateSurface(tile, 4).source.xyz, noisy.source.xyz);  // seeded
}

TEST(Simulation, SceneHasLidarAndPhotoOfTheSameWorld) {
  SceneSettings s;
  s.seed = 4;
  const Scene a = MakeScene(s), b = MakeScene(s);
  EXPECT_EQ(a.lidar.xyz, b.lidar.xyz);
  EXPECT_EQ(a.photo.xyz, b.photo.xyz);
  std::size_t through = 0, buildings = 0, trees = 0;
  for (std::size_t i = 0; i < a.lidar.size(); ++i) {
    if (a.lidar.return_number[i] == 2) {
      ++through;
      EXPECT_EQ(a.lidar.classification[i], 2);
    }
    buildings += a.lidar.classification[i] == 6;
    trees += a.lidar.classification[i] == 5;
  }
  EXPECT_GT(through, 1000u);
  EXPECT_GT(buildings, 1000u);
  EXPECT_GT(trees, 1000u);
  EXPECT_FALSE(a.photo.rgb.empty());
  // The ground truth really aligns the photo with the LiDAR.
  cloud::PointCloud aligned = a.photo;
  cloud::TransformInPlace(aligned, a.gt);
  const double before = eval::NearestNeighbourRmse(a.photo, a.lidar, 1.0).rmse;
  const double after = eval::NearestNeighbourRmse(aligned, a.lidar, 1.0).rmse;
  EXPECT_LT(after, 0.7 * before);
  EXPECT_LT(eval::DsmDifference(aligned, a.lidar, 1.0), 0.6);
}

TEST(Simulation, TransformFileRoundTripAndValidation) {
  testing::TempDir dir;
  const Eigen::Matrix4d m =
      cloud::RigidAboutPivot(Eigen::Vector3d(1, 2, 3), 0.3, Eigen::Vector3d(600000, 5e6, 100),
                             Eigen::Vector3d(1, -2, 0.5));
  WriteTransform(dir.File("t.txt"), m);
  EXPECT_EQ(ReadTransform(dir.File("t.txt")), m);
  testing::WriteText(dir.File("bad.txt"), "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
  EXPECT_THROW(ReadTransform(dir.File("bad.txt")), std::runtime_error);
  testing::WriteText(dir.File("scaled.txt"), "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THROW(ReadTransform(dir.File("scaled.txt")), std::runtime_error);
  // One uniform scale (a similarity: --scale-ppm truths, --transform similarity results) reads.
  Eigen::Matrix4d similar = m;
  similar.topLeftCorner<3, 3>() *= 1.004;
  WriteTransform(dir.File("similar.txt"), similar);
  EXPECT_LT((ReadTransform(dir.File("similar.txt")) - similar).norm(), 1e-9);
  testing::WriteText(dir.File("mirror.txt"), "-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THROW(ReadTransform(dir.File("mirror.txt")), std::runtime_error);
}

}  // namespace
}  // namespace lprnet::sim
