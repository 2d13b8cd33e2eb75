// The registration chain: tile consensus, fused output, precision at UTM magnitudes.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"
#include "test_util.h"

namespace lprnet::pipeline {
namespace {

TEST(Pipeline, ConsensusRejectsAWrongTile) {
  const Eigen::Vector3d pivot(600000, 5e6, 100);
  const Eigen::Matrix4d truth = cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.05, pivot,
                                                       Eigen::Vector3d(0.4, -0.3, 0.1));
  std::vector<TileResult> tiles(5);
  std::vector<Eigen::Vector3d> centres;
  for (int i = 0; i < 5; ++i) {
    centres.push_back(pivot + Eigen::Vector3d(60.0 * (i % 3), 60.0 * (i / 3), 0));
    // Small, different errors on the good tiles.
    tiles[i].transform = cloud::RigidAboutPivot(Eigen::Vector3d(0, 0, 1), 0.001 * (i - 2),
                                                centres[i], Eigen::Vector3d(0.01 * i, 0, 0)) *
                         truth;
  }
  tiles[3].transform =
      cloud::RigidAboutPivot(Eigen::Vector3d(1, 0, 0), 0.3, centres[3], Eigen::Vector3d(3, 0, 0)) *
      truth;
  const Eigen::Matrix4d combined = CombineTiles(tiles, centres, 2.0, 1.0);
  EXPECT_FALSE(tiles[3].inlier);
  EXPECT_TRUE(tiles[0].inlier && tiles[1].inlier && tiles[2].inlier && tiles[4].inlier);
  EXPECT_LT(eval::RotationErrorDeg(combined, truth), 0.1);
  EXPECT_LT(eval::TranslationErrorM(combined, truth, pivot), 0.05);
}

sim::Scene Scene(uint64_t seed) {
  sim::SceneSettings s;
  s.seed = seed;
  s.size_m = 80;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  s.epsg = 32632;
  return sim::MakeScene(s);
}

// An exact copy moved by a known transform, through the whole chain (unify, crop, CSF, tiles,
// IC-LK, consensus, ICP) at UTM-sized coordinates: nothing may be lost to precision.
TEST(Pipeline, RecoversAKnownMotionThroughTheWholeChain) {
  const sim::Scene scene = Scene(3);
  const cloud::PointCloud& target = scene.lidar;
  cloud::PointCloud source = target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.1, -0.1, 1), 0.04, cloud::Centroid(target),
                             Eigen::Vector3d(0.5, 0.3, -0.2));
  cloud::TransformInPlace(source, motion);
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  RegisterSettings learned;
  learned.learned = true;  // the paper's chain, learned solve included
  const RegisterResult r = Register(source, target, m, learned);
  EXPECT_TRUE(r.learned_accepted);
  EXPECT_FALSE(r.tiles.empty());
  const Eigen::Matrix4d truth = motion.inverse();
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.01);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.005);
  EXPECT_LT(r.rmse, r.rmse_initial);
  EXPECT_GT(r.ground_source, 0u);

  // The fused cloud: every point of both inputs, attributes kept, in the target's CRS.
  const cloud::PointCloud fused = Fuse(source, target, r.transform);
  EXPECT_EQ(fused.size(), source.size() + target.size());
  EXPECT_EQ(fused.classification.size(), fused.size());
  EXPECT_EQ(fused.crs.epsg, 32632);
  const Eigen::Vector3d back = fused.xyz[target.size()];
  EXPECT_LT((back - target.xyz[0]).norm(), 0.01);
}

TEST(Pipeline, MostlyGroundTilesKeepTheirGround) {
  sim::SceneSettings s;
  s.size_m = 60;
  s.buildings = 0;
  s.trees = 0;
  const sim::Scene scene = sim::MakeScene(s);  // bare terrain: CSF would leave nothing
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  RegisterSettings learned;
  learned.learned = true;
  const RegisterResult r = Register(scene.photo, scene.lidar, m, learned);
  EXPECT_TRUE(r.ground_kept);
  EXPECT_EQ(r.ground_source, 0u);
  EXPECT_FALSE(r.tiles.empty());
}

TEST(Pipeline, TooLittleDataIsAClearError) {
  cloud::PointCloud a, b;
  a.xyz = b.xyz = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  RegisterSettings s;
  s.remove_ground = false;
  EXPECT_THROW(Register(a, b, m, s), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::pipeline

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
  const model::Model m = model::Model::Load(LPRNET_DEFAULT_MODEL);
  RegisterSettings s;
  s.coarse = "off";
  // Without it the footprints barely overlap: nothing is left to register on.
  EXPECT_THROW(Register(p.source, p.target, m, s), std::invalid_argument);
  s.coarse = "auto";
  const RegisterResult with = Register(p.source, p.target, m, s);
  EXPECT_TRUE(with.coarse_applied);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  EXPECT_LT(eval::RotationErrorDeg(with.transform, p.truth), 1.0);
  EXPECT_LT(eval::TranslationErrorM(with.transform, p.truth, pivot), 0.3);
  // An already aligned pair keeps the identity start under "auto".
  const RegisterResult aligned = Register(p.target, p.target, m, s);
  EXPECT_FALSE(aligned.coarse_applied);
  EXPECT_LT(eval::RotationErrorDeg(aligned.transform, Eigen::Matrix4d::Identity()), 0.01);
}

}  // namespace
}  // namespace lprnet::pipeline

namespace lprnet::pipeline {
namespace {

TEST(Coarse, HeightShiftFindsAHorizontalOffsetAndLeavesAMatchAlone) {
  sim::SceneSettings s;
  s.seed = 9;
  s.size_m = 60;
  s.make_photo = false;
  const cloud::PointCloud target = sim::MakeScene(s).lidar;
  cloud::PointCloud source = target;
  for (auto& p : source.xyz) p += Eigen::Vector3d(0.8, -0.6, 0);
  const Eigen::Vector2d d = solve::HeightShift(source, target, Eigen::Matrix4d::Identity());
  EXPECT_NEAR(d.x(), -0.8, 0.26);
  EXPECT_NEAR(d.y(), 0.6, 0.26);
  EXPECT_EQ(solve::HeightShift(target, target, Eigen::Matrix4d::Identity()),
            Eigen::Vector2d::Zero());
}

}  // namespace
}  // namespace lprnet::pipeline

#include "lprnet/io/formats.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "test_util.h"

namespace lprnet::pipeline {
namespace {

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
  const model::Model m = model::Model::Load(LPRNET_DEFAULT_MODEL);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  RegisterSettings s;
  const RegisterResult verified = Register(p.source, p.target, m, s);
  EXPECT_LT(eval::RotationErrorDeg(verified.transform, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(verified.transform, p.gt, pivot), 0.1);
  s.coarse_verify = false;  // the best peak alone
  const RegisterResult unverified = Register(p.source, p.target, m, s);
  EXPECT_GT(eval::RotationErrorDeg(unverified.transform, p.gt), 30.0);
}

}  // namespace
}  // namespace lprnet::pipeline

namespace lprnet::pipeline {
namespace {

// Heterogeneous pair 2 of the benchmark (a tile of the single-strip Haus29 LiDAR, scan lattice
// 0.42 x 0.25 m): point-to-point ICP settles one scan line (0.25 m) off, point-to-plane does not.
TEST(Pipeline, PointToPlaneIcpAvoidsTheScanLatticeOnRealData) {
  cloud::PointCloud lidar =
      io::ReadCloud(lprnet::testing::DataFile("lidar/Haus29_ID04_FWF_V13_amp.las"));
  preprocess::ToMetres(lidar);
  lidar.crs = cloud::Crs{};
  const sim::SimulatedPair p = sim::SimulateHetero(BenchTile(lidar, 102, 3000), 1002);
  const model::Model m = model::Model::Load(LPRNET_DEFAULT_MODEL);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  RegisterSettings s;
  s.coarse_verify = false;  // the same start for both metrics: the best correlation peak
  const RegisterResult plane = Register(p.source, p.target, m, s);
  EXPECT_LT(eval::RotationErrorDeg(plane.transform, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(plane.transform, p.gt, pivot), 0.1);
  s.icp.point_to_plane = false;
  const RegisterResult point = Register(p.source, p.target, m, s);
  EXPECT_GT(eval::TranslationErrorM(point.transform, p.gt, pivot), 0.2);
}

}  // namespace
}  // namespace lprnet::pipeline
