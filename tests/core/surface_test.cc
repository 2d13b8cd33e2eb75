// Surface matching (heights against the target's DSM) and when the chain uses it.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <random>
#include <set>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/surface.h"

namespace lprnet::solve {
namespace {

constexpr double kE = 500000, kN = 5400000;  // UTM-sized coordinates

// Height of a block scene: ground with a gentle slope and a few flat roofs.
double Height(double x, double y) {
  double z = 100 + 0.02 * x - 0.01 * y;
  const double roofs[4][5] = {
      {10, 10, 22, 18, 8}, {35, 8, 48, 20, 12}, {12, 32, 20, 45, 6}, {30, 30, 45, 44, 9}};
  for (const auto& r : roofs) {
    if (x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3]) z = 100 + r[4];
  }
  return z;
}

// LiDAR: the surface at 8 points / m^2 plus the walls under roof edges.
cloud::PointCloud Lidar(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 56);
  std::normal_distribution<double> n(0, 0.03);
  cloud::PointCloud c;
  for (int i = 0; i < 56 * 56 * 8; ++i) {
    const double x = u(rng), y = u(rng);
    c.xyz.emplace_back(kE + x, kN + y, Height(x, y) + n(rng));
  }
  return c;
}

// A surface model: new samples of the surface blurred over 1.5 m, height noise 0.15 m.
cloud::PointCloud SurfaceModel(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(2, 54);
  std::normal_distribution<double> n(0, 0.15);
  cloud::PointCloud c;
  for (int i = 0; i < 52 * 52 * 5; ++i) {
    const double x = u(rng), y = u(rng);
    double z = 0;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy) z += Height(x + 0.5 * dx, y + 0.5 * dy) / 9;
    c.xyz.emplace_back(kE + x, kN + y, z + n(rng));
  }
  return c;
}

TEST(Surface, HeightsRecoverAKnownMotionOfABlurredSurfaceModel) {
  std::mt19937_64 rng(5);
  const cloud::PointCloud target = Lidar(rng);
  cloud::PointCloud source = SurfaceModel(rng);
  const Eigen::Vector3d pivot(kE + 28, kN + 28, 105);
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.6 * M_PI / 180, pivot, {0.4, -0.3, 0.2});
  cloud::TransformInPlace(source, motion);
  const Eigen::Matrix4d truth = motion.inverse();
  const SurfaceMatchResult r = MatchSurface(source, target, Eigen::Matrix4d::Identity());
  // From 0.6 deg and 0.55 m: four roofs pin the yaw to about a tenth of a degree.
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.3);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, pivot), 0.08);
  EXPECT_GT(r.iterations, 0);
  EXPECT_GT(r.used, source.size() / 2);
  EXPECT_LT(r.rmse_m, 0.3);
}

TEST(Surface, AFlatFieldFixesHeightAndTiltButLeavesTheHorizontalAlone) {
  std::mt19937_64 rng(6);
  std::uniform_real_distribution<double> u(0, 50);
  cloud::PointCloud target, source;
  for (int i = 0; i < 20000; ++i) target.xyz.emplace_back(kE + u(rng), kN + u(rng), 50.0);
  for (int i = 0; i < 8000; ++i) source.xyz.emplace_back(kE + u(rng), kN + u(rng), 50.4);
  const SurfaceMatchResult r = MatchSurface(source, target, Eigen::Matrix4d::Identity());
  const Eigen::Vector4d p(kE + 25, kN + 25, 50.4, 1);  // lands on the plane
  EXPECT_NEAR((r.transform * p).z(), 50.0, 0.01);
  // Nothing pins x and y: the damped solve must not invent a motion.
  EXPECT_LT((r.transform * p - p).head<2>().norm(), 0.01);
}

// A 200 m block of flat-roofed buildings on a gentle slope, one every 25 m of varied size.
double BlockHeight(double x, double y) {
  double z = 100 + 0.01 * x + 0.005 * y;
  const int i = static_cast<int>(std::floor(x / 25)), j = static_cast<int>(std::floor(y / 25));
  const double half = 4 + (i * 7 + j * 3) % 4, tall = 5 + (i * 5 + j * 11) % 8;
  if (std::fabs(x - (25 * i + 12.5)) < half && std::fabs(y - (25 * j + 12.5)) < half * 0.8)
    z += tall;
  return z;
}

// Similarity (issue 13): a photogrammetric block 4 000 ppm too large. Its samples are not the
// LiDAR's points, so ICP's matched pairs barely see the scale; the heights' edges and relief do.
TEST(Surface, HeightsRecoverTheScaleOfABlockButNotOfATile) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0, 200);
  std::normal_distribution<double> n(0, 0.03), nz(0, 0.15);
  cloud::PointCloud target, source;
  for (int i = 0; i < 200 * 200 * 4; ++i) {
    const double x = u(rng), y = u(rng);
    target.xyz.emplace_back(kE + x, kN + y, BlockHeight(x, y) + n(rng));
  }
  for (int i = 0; i < 200 * 200 * 2; ++i) {
    const double x = u(rng), y = u(rng);
    double z = 0;  // blurred over 1.5 m, as a photogrammetric surface
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy) z += BlockHeight(x + 0.5 * dx, y + 0.5 * dy) / 9;
    source.xyz.emplace_back(kE + x, kN + y, z + nz(rng));
  }
  const Eigen::Vector3d c(kE + 100, kN + 100, 104);
  Eigen::Matrix4d scaling = Eigen::Matrix4d::Identity();
  scaling.topLeftCorner<3, 3>() *= 1.004;
  scaling.topRightCorner<3, 1>() = (1 - 1.004) * c;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.1 * M_PI / 180, c, {0.2, -0.1, 0.1}) *
      scaling;
  cloud::TransformInPlace(source, motion);
  SurfaceMatchSettings s;
  s.estimate_scale = true;
  const SurfaceMatchResult r = MatchSurface(source, target, Eigen::Matrix4d::Identity(), s);
  // The blurred edges against the DSM's highest returns leave ~200 ppm at 200 m (less on
  // larger blocks: 75 ppm on a generated 500 m one, docs/BENCHMARKS.md).
  EXPECT_NEAR(eval::ScaleOf(r.transform), 1 / 1.004, 300e-6);
  EXPECT_LT(eval::TranslationErrorM(r.transform, motion.inverse(), c), 0.05);
  s.estimate_scale = false;
  EXPECT_NEAR(eval::ScaleOf(MatchSurface(source, target, Eigen::Matrix4d::Identity(), s).transform),
              1.0, 1e-12);
  // A 60 m tile of the same block: its blurred edges would bias a scale, so none is solved.
  cloud::PointCloud tile;
  for (const Eigen::Vector3d& p : source.xyz)
    if ((p - c).head<2>().cwiseAbs().maxCoeff() < 30) tile.xyz.push_back(p);
  s.estimate_scale = true;
  EXPECT_NEAR(eval::ScaleOf(MatchSurface(tile, target, Eigen::Matrix4d::Identity(), s).transform),
              1.0, 1e-12);
}

// One stray target point 1 000 km away must not size the DSM (memory the request controls).
TEST(Surface, AStrayFarTargetPointDoesNotSizeTheGrid) {
  std::mt19937_64 rng(7);
  cloud::PointCloud target = Lidar(rng);
  cloud::PointCloud source = SurfaceModel(rng);
  const Eigen::Vector3d pivot(kE + 28, kN + 28, 105);
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.0, pivot, {0.3, 0.2, 0.1});
  cloud::TransformInPlace(source, motion);
  target.xyz.emplace_back(kE + 1e6, kN + 1e6, 100);
  const SurfaceMatchResult r = MatchSurface(source, target, Eigen::Matrix4d::Identity());
  EXPECT_LT(eval::TranslationErrorM(r.transform, motion.inverse(), pivot), 0.08);
}

// Points over occupied 1 m cells: counted in a bitmap over a compact cloud, by sorting cell keys
// over a sparse wide one; both against a set of the cells.
TEST(Surface, PointsPerSquareMetreCountsOccupiedCellsOfCompactAndSparseClouds) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 40);
  cloud::PointCloud compact, sparse;
  for (int i = 0; i < 6000; ++i) {
    const Eigen::Vector3d p(500000 + u(rng), 4000000 + u(rng) * 0.5, u(rng));
    compact.xyz.push_back(p);
    // Two clusters 30 km apart: a bitmap over their bounds would be a billion cells.
    sparse.xyz.push_back(p + Eigen::Vector3d(i % 2 ? 30000 : 0, i % 2 ? 30000 : 0, 0));
  }
  for (const cloud::PointCloud* c : {&compact, &sparse}) {
    std::set<std::pair<long long, long long>> cells;
    for (const auto& p : c->xyz)
      cells.emplace(static_cast<long long>(std::floor(p.x())),
                    static_cast<long long>(std::floor(p.y())));
    EXPECT_DOUBLE_EQ(PointsPerSquareMetre(*c), 6000.0 / static_cast<double>(cells.size()));
  }
  EXPECT_EQ(PointsPerSquareMetre(cloud::PointCloud{}), 0.0);
}

TEST(Surface, OnlyASourceWithoutLidarsSignatureLooksLikeASurfaceModel) {
  cloud::PointCloud c;
  c.xyz = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_TRUE(pipeline::LooksLikeSurfaceModel(c));
  c.rgb = {{1, 2, 3}, {4, 5, 6}};
  EXPECT_TRUE(pipeline::LooksLikeSurfaceModel(c));  // colour is what photogrammetry has
  c.intensity = {0, 0};
  EXPECT_TRUE(pipeline::LooksLikeSurfaceModel(c));
  c.intensity = {0, 17};
  EXPECT_FALSE(pipeline::LooksLikeSurfaceModel(c));
  c.intensity.clear();
  c.number_of_returns = {1, 1};
  EXPECT_TRUE(pipeline::LooksLikeSurfaceModel(c));
  c.number_of_returns = {1, 2};
  EXPECT_FALSE(pipeline::LooksLikeSurfaceModel(c));
}

TEST(Surface, TheChainMatchesHeightsForASurfaceModelSourceOnlyWhenAsked) {
  sim::SceneSettings ss;
  ss.seed = 3;
  const sim::Scene scene = sim::MakeScene(ss);
  for (const auto mode :
       {pipeline::SurfaceMatch::kAuto, pipeline::SurfaceMatch::kOff, pipeline::SurfaceMatch::kOn}) {
    pipeline::RegisterSettings s;
    s.surface_match = mode;
    cloud::PointCloud source = scene.photo;
    if (mode == pipeline::SurfaceMatch::kOn) source.intensity.assign(source.size(), 100);
    const pipeline::RegisterResult r = pipeline::Register(source, scene.lidar, s);
    const bool expected = mode != pipeline::SurfaceMatch::kOff;
    EXPECT_EQ(r.surface_matched, expected) << pipeline::SurfaceMatchName(mode);
    bool staged = false;
    for (const auto& [name, ms] : r.stage_ms) staged = staged || name == "surface_match";
    EXPECT_EQ(staged, expected);
    const Eigen::Vector3d pivot = cloud::Centroid(scene.photo);
    EXPECT_LT(eval::TranslationErrorM(r.transform, scene.gt, pivot), 0.3);
  }
}

}  // namespace
}  // namespace lprnet::solve
