// The coarse stage: the search itself, and the verification that picks the chain's start.
#include <gtest/gtest.h>

#include <cstdlib>

#include <Eigen/LU>

#include "lprnet/cloud/raster.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"
#include "test_util.h"

namespace lprnet::pipeline {
namespace {

// The photogrammetry view of a scene moved much further than ICP reaches: 25 deg of yaw, a
// 3 deg tilt and 150 m / 40 m of shift.
lprnet::testing::KnownPair MakeFarPair() {
  sim::SceneSettings s;
  s.seed = 6;
  s.size_m = 100;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  s.misalignment = {0.0, 0.0};
  const sim::Scene scene = sim::MakeScene(s);
  lprnet::testing::KnownPair p;
  p.target = scene.lidar;
  p.source = scene.photo;
  const Eigen::Matrix4d away = cloud::RigidAboutPivot(
      Eigen::Vector3d(0.12, 0, 1).normalized(), 25.3 * 3.14159265358979 / 180,
      cloud::Centroid(p.source), Eigen::Vector3d(150, -90, 40));
  cloud::TransformInPlace(p.source, away);
  p.truth = scene.gt * away.inverse();
  return p;
}

TEST(Coarse, FindsYawTiltAndHundredsOfMetres) {
  const lprnet::testing::KnownPair p = MakeFarPair();
  const solve::CoarseResult c = solve::CoarseAlign(p.source, p.target);
  EXPECT_LT(eval::RotationErrorDeg(c.transform, p.truth), 2.5);
  EXPECT_LT(eval::TranslationErrorM(c.transform, p.truth, cloud::Centroid(p.source)), 2.5);
  EXPECT_GT(c.score, c.runner_up);
  // The peaks handed to the verification: the best first, then falling scores.
  ASSERT_FALSE(c.candidates.empty());
  EXPECT_LE(c.candidates.size(), 6u);
  EXPECT_TRUE(c.candidates.front().transform.isApprox(c.transform));
  EXPECT_DOUBLE_EQ(c.candidates.front().score, c.score);
  for (std::size_t k = 1; k < c.candidates.size(); ++k)
    EXPECT_LE(c.candidates[k].score, c.candidates[k - 1].score);
}

TEST(Coarse, PipelineUsesItWhenNeededAndNotOtherwise) {
  const lprnet::testing::KnownPair p = MakeFarPair();
  RegisterSettings s;
  s.coarse = CoarseMode::kOff;
  // Without it the footprints barely overlap: nothing is left to register on.
  EXPECT_THROW(Register(p.source, p.target, s), std::invalid_argument);
  s.coarse = CoarseMode::kAuto;
  const RegisterResult with = Register(p.source, p.target, s);
  EXPECT_TRUE(with.coarse_applied);
  EXPECT_GT(with.coarse_share, 0.5);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  EXPECT_LT(eval::RotationErrorDeg(with.transform, p.truth), 1.0);
  EXPECT_LT(eval::TranslationErrorM(with.transform, p.truth, pivot), 0.3);
  // An already aligned pair keeps the identity start under "auto".
  const RegisterResult aligned = Register(p.target, p.target, s);
  EXPECT_FALSE(aligned.coarse_applied);
  EXPECT_LT(eval::RotationErrorDeg(aligned.transform, Eigen::Matrix4d::Identity()), 0.01);
}

// One far-away point must not size a raster that overflows: the search refuses the clouds.
TEST(Coarse, AbsurdExtentIsRefusedNotOverflowed) {
  lprnet::testing::KnownPair p = MakeFarPair();
  for (double x : {1e4, 1e11, 1e13}) {
    cloud::PointCloud source = p.source;
    source.xyz[0].x() += x;
    EXPECT_THROW(solve::CoarseAlign(source, p.target), std::invalid_argument) << x;
  }
  EXPECT_THROW(cloud::GridFrame(0, 0, 1e12, 1e12, 1.0), std::invalid_argument);
  EXPECT_THROW(cloud::GridFrame(0, 0, NAN, 1, 1.0), std::invalid_argument);
  EXPECT_EQ(cloud::GridFrame(0, 0, 9.5, 4.5, 1.0).width, 10);
}

// Heterogeneous pair 28 of the benchmark (a tile of the real cross-source LiDAR, 11 deg of
// tilt): the height rasters' best correlation peak is 70 deg off; the verification by a quick
// ICP from every peak and the delivered pose finds the right start.
TEST(Coarse, VerificationOverrulesAWrongCorrelationPeakOnRealData) {
  cloud::PointCloud lidar = io::ReadCloud(lprnet::testing::DataFile("cross_source/pc.las"));
  preprocess::ToMetres(lidar);
  lidar.crs = cloud::Crs{};
  const sim::SimulatedPair p = sim::SimulateHetero(BenchTile(lidar, 128, 3000), 1028);
  const solve::CoarseResult peak = solve::CoarseAlign(preprocess::VoxelDownsample(p.source, 1.0),
                                                      preprocess::VoxelDownsample(p.target, 1.0));
  EXPECT_GT(eval::RotationErrorDeg(peak.transform, p.gt), 30.0);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  const RegisterResult verified = Register(p.source, p.target);
  EXPECT_LT(eval::RotationErrorDeg(verified.transform, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(verified.transform, p.gt, pivot), 0.1);
}

// A block too large for one sweep at 2 m: the sweep runs on a coarser raster and its peaks are
// searched again at 2 m. It must find the far pose as the small tiles' sweep does, and give
// the same answer on one thread as on several.
TEST(Coarse, ABlockIsSweptCoarseThenRefinedAndThreadsAgree) {
  sim::SceneSettings s;
  s.seed = 5;
  s.size_m = 300;
  s.buildings = 22;
  s.trees = 220;
  s.lidar_density = 2;
  s.photo_density = 2;
  s.misalignment = {0.0, 0.0};
  const sim::Scene scene = sim::MakeScene(s);
  cloud::PointCloud source = preprocess::VoxelDownsample(scene.photo, 1.0);
  const cloud::PointCloud target = preprocess::VoxelDownsample(scene.lidar, 1.0);
  const Eigen::Matrix4d away =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), -61.0 * 3.14159265358979 / 180,
                             cloud::Centroid(source), Eigen::Vector3d(-70, 45, 12));
  cloud::TransformInPlace(source, away);
  const Eigen::Matrix4d truth = scene.gt * away.inverse();
  ::setenv("LPRNET_THREADS", "1", 1);
  const solve::CoarseResult one = solve::CoarseAlign(source, target);
  ::unsetenv("LPRNET_THREADS");
  const solve::CoarseResult many = solve::CoarseAlign(source, target);
  EXPECT_LT(eval::RotationErrorDeg(many.transform, truth), 2.5);
  EXPECT_LT(eval::TranslationErrorM(many.transform, truth, cloud::Centroid(source)), 2.5);
  EXPECT_GT(many.score, many.runner_up);
  EXPECT_TRUE(one.transform.isApprox(many.transform, 0));
  EXPECT_EQ(one.score, many.score);
  ASSERT_EQ(one.candidates.size(), many.candidates.size());
  EXPECT_GE(many.candidates.size(), 2u);
}

}  // namespace
}  // namespace lprnet::pipeline
