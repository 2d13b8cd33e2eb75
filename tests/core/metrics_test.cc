// Each metric against a case computed by hand.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "test_util.h"

namespace lprnet::eval {
namespace {

cloud::PointCloud Points(std::vector<Eigen::Vector3d> p) {
  cloud::PointCloud c;
  c.xyz = std::move(p);
  return c;
}

TEST(Metrics, NearestNeighbourRmseByHand) {
  // Distances 0, 1 and 3 to the nearest target point: RMSE = sqrt((0 + 1 + 9) / 3).
  const auto target = Points({{600000, 5e6, 0}, {600010, 5e6, 0}});
  const auto source = Points({{600000, 5e6, 0}, {600001, 5e6, 0}, {600010, 5e6, 3}});
  const NnStats all = NearestNeighbourRmse(source, target);
  EXPECT_NEAR(all.rmse, std::sqrt(10.0 / 3.0), 1e-9);
  EXPECT_NEAR(all.mean, 4.0 / 3.0, 1e-9);
  EXPECT_DOUBLE_EQ(all.median, 1.0);
  const NnStats capped = NearestNeighbourRmse(source, target, 2.0);
  EXPECT_EQ(capped.counted, 2u);
  EXPECT_NEAR(capped.rmse, std::sqrt(0.5), 1e-9);
  EXPECT_NEAR(capped.inlier_fraction, 2.0 / 3.0, 1e-12);
}

TEST(Metrics, DsmDifferenceByHand) {
  // Cell (0,0): max 5 vs 4 -> 1; cell (1,0): 2 vs 5 -> 3; cell (2,0) only in a.
  const auto a = Points({{0.5, 0.5, 5}, {0.6, 0.4, 1}, {1.5, 0.5, 2}, {2.5, 0.5, 9}});
  const auto b = Points({{0.2, 0.2, 4}, {1.7, 0.3, 5}});
  DsmGrid diff;
  std::size_t cells = 0;
  EXPECT_DOUBLE_EQ(DsmDifference(a, b, 1.0, &diff, &cells), 2.0);
  EXPECT_EQ(cells, 2u);
  EXPECT_DOUBLE_EQ(diff.z[0], 1.0);
  EXPECT_DOUBLE_EQ(diff.z[1], -3.0);
  EXPECT_TRUE(std::isnan(diff.z[2]));
}

// A surface model's DSM by cell means: eight noisy samples per cell of a flat surface against
// a LiDAR's exact one. The highest sample sits ~1.4 sigma high; the mean stays on the surface.
TEST(Metrics, AMeanCellDsmLeavesASurfaceModelsNoiseOut) {
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0, 0.15);
  std::uniform_real_distribution<double> u(0, 1);
  cloud::PointCloud photo, lidar;
  for (int i = 0; i < 20; ++i) {
    for (int j = 0; j < 20; ++j) {
      lidar.xyz.emplace_back(i + 0.5, j + 0.5, 10.0);
      for (int k = 0; k < 8; ++k) photo.xyz.emplace_back(i + u(rng), j + u(rng), 10 + noise(rng));
    }
  }
  const double highest = DsmDifference(photo, lidar, 1.0);
  const double mean = DsmDifference(photo, lidar, 1.0, nullptr, nullptr, DsmCells::kMean);
  EXPECT_GT(highest, 0.15);
  EXPECT_LT(mean, 0.06);
  DsmGrid frame = CommonFrame(photo, lidar, 1.0);
  const DsmGrid m = RasterizeMeanZ(photo, frame);
  double sum = 0;
  int n = 0;
  for (const auto& p : photo.xyz) {
    if (p.x() < 1 && p.y() < 1) {
      sum += p.z();
      ++n;
    }
  }
  EXPECT_NEAR(m.z[0], sum / n, 1e-12);
}

TEST(Metrics, RotationTranslationAndRmseT) {
  const Eigen::Vector3d pivot(600000, 5e6, 100);
  const Eigen::Matrix4d truth =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.2, pivot, Eigen::Vector3d(1, 0, 0));
  const Eigen::Matrix4d est = cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.2 + M_PI / 18,
                                                     pivot, Eigen::Vector3d(1, 0.5, 0));
  EXPECT_NEAR(RotationErrorDeg(est, truth), 10.0, 1e-9);
  EXPECT_NEAR(TranslationErrorM(est, truth, pivot), 0.5, 1e-6);
  // About the pivot the difference is a 10 deg rotation difference plus the 0.5 m shift:
  // ||dT||_F^2 = 4 (1 - cos a) + 0.25 for two rotation blocks differing by angle a.
  const double a = M_PI / 18;
  const double fro = std::sqrt(4 * (1 - std::cos(a)) + 0.25);
  EXPECT_NEAR(RmseT({est}, {truth}, {pivot}), std::sqrt(fro), 1e-6);
  // Eq. 13 averages Frobenius norms, then takes the root.
  EXPECT_NEAR(RmseT({est, truth}, {truth, truth}, {pivot, pivot}), std::sqrt(fro / 2), 1e-6);
  EXPECT_TRUE(Success(0.9, 0.09, true));
  EXPECT_FALSE(Success(1.1, 0.09, true));
  EXPECT_TRUE(Success(4.9, 0.29, false));
  EXPECT_FALSE(Success(4.9, 0.31, false));
}

TEST(Metrics, HeatMapPng) {
  testing::TempDir dir;
  DsmGrid g;
  g.width = 3;
  g.height = 2;
  g.z = {-3, 0, 3, std::nan(""), 1, -1};
  WriteDsmDifferencePng(dir.File("d.png"), {g, g});
  const auto bytes = testing::ReadBytes(dir.File("d.png"));
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.begin() + 8),
            (std::vector<uint8_t>{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'}));
  // IHDR width = two panels and a 4-pixel gap.
  const uint32_t width = (bytes[16] << 24) | (bytes[17] << 16) | (bytes[18] << 8) | bytes[19];
  EXPECT_EQ(width, 10u);
}

}  // namespace
}  // namespace lprnet::eval
