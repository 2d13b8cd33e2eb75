// The chain with its learned stage: tiles, per-tile IC-LK with a network, consensus, ICP.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/model.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/iclk.h"
#include "test_util.h"

namespace lprnet::pipeline {
namespace {

// Pair k of `lprnet bench --protocol P` cut from one of its files (tile 100 + k, seed 1000 + k).
sim::SimulatedPair BenchPair(const char* file, const std::string& protocol, int k) {
  cloud::PointCloud lidar = io::ReadCloud(lprnet::testing::DataFile(file));
  preprocess::ToMetres(lidar);
  lidar.crs = cloud::Crs{};
  const cloud::PointCloud tile = BenchTile(lidar, 100 + k, 3000);
  const auto seed = static_cast<uint64_t>(1000 + k);
  return protocol == "paper"    ? sim::SimulatePaper(tile, seed)
         : protocol == "hetero" ? sim::SimulateHetero(tile, seed)
                                : sim::SimulateSurface(tile, seed);
}

// A bench pair through a chain with the embedded model, whose learned pose is right (< 1 deg):
// the learned start is accepted and the chain ends strict (1 deg / 0.1 m).
RegisterResult ExpectTheRightLearnedStartKept(const sim::SimulatedPair& p,
                                              const std::string& method) {
  const auto solver = solve::MakeLearnedSolver(model::Model::Load(LPRNET_DEFAULT_MODEL));
  const RegisterResult r = Register(p.source, p.target, MethodSettings(method), solver.get());
  EXPECT_LT(eval::RotationErrorDeg(r.transform_learned, p.gt), 1.0);
  EXPECT_TRUE(r.learned_accepted);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(r.transform, p.gt, cloud::Centroid(p.source)), 0.1);
  return r;
}

// An exact copy moved by a known transform, through the whole chain (unify, crop, CSF, tiles,
// IC-LK of models/lk/2, consensus, ICP) at UTM-sized coordinates: nothing may be lost to precision.
TEST(LearnedChain, RecoversAKnownMotionThroughTheWholeChain) {
  const sim::Scene scene = lprnet::testing::UtmScene(3);
  const cloud::PointCloud& target = scene.lidar;
  cloud::PointCloud source = target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.1, -0.1, 1), 0.04, cloud::Centroid(target),
                             Eigen::Vector3d(0.5, 0.3, -0.2));
  cloud::TransformInPlace(source, motion);
  const model::Model m = model::Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../../lk/2");
  RegisterSettings learned;
  learned.learned = true;  // the learned solve where the coarse stage was, then ICP
  learned.coarse = CoarseMode::kOff;
  const RegisterResult r = Register(source, target, learned, solve::MakeLearnedSolver(m).get());
  EXPECT_TRUE(r.learned_accepted);
  EXPECT_FALSE(r.tiles.empty());
  const Eigen::Matrix4d truth = motion.inverse();
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.01);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.005);
  EXPECT_LT(r.rmse, r.rmse_initial);
  EXPECT_GT(r.ground_source, 0u);
  ASSERT_GT(r.stage_ms.size(), 3u);
  EXPECT_EQ(r.stage_ms[3].first, "solve");  // after unify, crop, ground
  EXPECT_LT(eval::TranslationErrorM(r.transform_learned, truth, cloud::Centroid(source)),
            eval::TranslationErrorM(Eigen::Matrix4d::Identity(), truth, cloud::Centroid(source)));
}

// Heterogeneous pair 57 of the benchmark (an autzen tile, 30 deg / 2 m). On the non-ground
// points (the paper's solve) the learned consensus of models/lk/2 passes the tile guard, but
// refined from it ICP ends 15 deg / 9 m off; the refinement from the coarse pose explains more
// of the source, so it is delivered instead. With the ground (the default) the learned start
// is right and is kept.
TEST(LearnedChain, ALearnedStartThatRefinesWorseIsDropped) {
  const sim::SimulatedPair p = BenchPair("lidar/autzen_trim.las", "hetero", 57);
  const model::Model m = model::Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../../lk/2");
  const auto solver = solve::MakeLearnedSolver(m);
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  RegisterSettings learned;
  learned.learned = true;
  learned.learned_with_ground = false;
  const RegisterResult r = Register(p.source, p.target, learned, solver.get());
  EXPECT_FALSE(r.learned_accepted);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(r.transform, p.gt, pivot), 0.1);
  // The learned consensus itself was the wrong start the guard let through.
  EXPECT_FALSE(r.tiles.empty());
  EXPECT_GT(eval::TranslationErrorM(r.transform_learned, p.gt, pivot), 0.1);
  learned.learned_with_ground = true;
  const RegisterResult g = Register(p.source, p.target, learned, solver.get());
  EXPECT_TRUE(g.learned_accepted);
  EXPECT_LT(eval::TranslationErrorM(g.transform_learned, p.gt, pivot), 0.1);
  EXPECT_LT(eval::TranslationErrorM(g.transform, p.gt, pivot), 0.1);
}

// Heterogeneous pair 34 of the benchmark (a pc.las tile, 30 deg / 2 m off), the paper's chain
// (learned solve, then plain ICP): the embedded model's consensus is right, and the chain used
// to drop it because the NN-RMSE of the points within 1 m was lower at the start, where none
// was within reach (an RMSE over no points: 0), than at the consensus; refined from the unmoved
// start it then ended 1.6 deg / 1.07 m off. Judged with every point counted, the consensus is
// kept.
TEST(LearnedChain, ARightLearnedPoseIsNotJudgedOnlyOnThePointsWithinReach) {
  const RegisterResult r =
      ExpectTheRightLearnedStartKept(BenchPair("cross_source/pc.las", "hetero", 34), "paper");
  EXPECT_TRUE(std::isnan(r.rmse_initial));  // no source point within 1 m at the start
  EXPECT_LT(r.rmse_unrefined, 0.5);
}

// Surface-model pair 22 of the benchmark (a pc.las tile, 30 deg / 2 m), the `learned` chain
// (the learned solve in place of the coarse stage): the learned pose is right, and ICP's pass on
// the non-ground points (332 on a flat tile) slid it 90 deg; the refinement from the unmoved
// start failed too, so the pair ended 138 deg / 11 m off. A non-ground pass that moves a
// verified learned start beyond the learned solve's own error is dropped.
TEST(LearnedChain, ICPDoesNotSlideAVerifiedLearnedStartAway) {
  ExpectTheRightLearnedStartKept(BenchPair("cross_source/pc.las", "surface", 22), "learned");
}

// IRLS on the tokens' residuals (IclkSettings::robust_scale, issue 12): heterogeneous pairs 6
// (an autzen tile) and 44 (Haus29) of the benchmark, the solve alone with models/default/4
// (trained by least squares, the default when the weights came) from 30 deg / 2 m. Their sparse
// photogrammetry-like sources leave some patches far from their LiDAR counterparts; by least
// squares they pull the pose 0.11-0.12 m off, with the Huber weights it ends within 0.05 m.
TEST(LearnedChain, RobustTokenWeightsBringSparseSourcesCloser) {
  const auto solver =
      solve::MakeLearnedSolver(model::Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../4"));
  RegisterSettings robust = MethodSettings("lprnet-alone"), plain = robust;
  plain.iclk.robust_scale = 0;
  ASSERT_GT(robust.iclk.robust_scale, 0);  // the default reweights
  for (const auto& [file, k] :
       {std::pair{"lidar/autzen_trim.las", 6}, {"lidar/Haus29_ID04_FWF_V13_amp.las", 44}}) {
    const sim::SimulatedPair p = BenchPair(file, "hetero", k);
    const Eigen::Vector3d pivot = cloud::Centroid(p.source);
    const RegisterResult r = Register(p.source, p.target, robust, solver.get());
    const RegisterResult l = Register(p.source, p.target, plain, solver.get());
    EXPECT_LT(eval::RotationErrorDeg(r.transform_learned, p.gt), 1.0) << k;
    EXPECT_LT(eval::TranslationErrorM(r.transform_learned, p.gt, pivot), 0.06) << k;
    EXPECT_GT(eval::TranslationErrorM(l.transform_learned, p.gt, pivot), 0.1) << k;
  }
}

// models/fast/1 (default/3's recipe at half the embedding width) ships as a working model:
// its solve alone registers paper pair 4 of the benchmark (a pc.las tile) strictly.
TEST(LearnedChain, TheFastModelShipsAndSolves) {
  const model::Model fast = model::Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../../fast/1");
  EXPECT_EQ(fast.config().embed_dim, 64);
  EXPECT_EQ(fast.config().embed_dim * 2,
            model::Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../3").config().embed_dim);
  const sim::SimulatedPair p = BenchPair("cross_source/pc.las", "paper", 4);
  const auto solver = solve::MakeLearnedSolver(fast);
  const RegisterResult r =
      Register(p.source, p.target, MethodSettings("lprnet-alone"), solver.get());
  EXPECT_LT(eval::RotationErrorDeg(r.transform_learned, p.gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(r.transform_learned, p.gt, cloud::Centroid(p.source)), 0.1);
}

TEST(LearnedChain, MostlyGroundTilesKeepTheirGround) {
  sim::SceneSettings s;
  s.size_m = 60;
  s.buildings = 0;
  s.trees = 0;
  const sim::Scene scene = sim::MakeScene(s);  // bare terrain: CSF would leave nothing
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  RegisterSettings learned;
  learned.learned = true;
  const RegisterResult r =
      Register(scene.photo, scene.lidar, learned, solve::MakeLearnedSolver(m).get());
  EXPECT_TRUE(r.ground_kept);
  EXPECT_EQ(r.ground_source, 0u);
  EXPECT_FALSE(r.tiles.empty());
}

}  // namespace
}  // namespace lprnet::pipeline
