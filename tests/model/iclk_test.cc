// The feature-metric IC-LK solver with a network.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <atomic>
#include <memory>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/patch/patch.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/iclk.h"
#include "lprnet/solve/learned.h"
#include "test_util.h"

namespace lprnet::solve {
namespace {

// A generated tile at UTM-sized coordinates (~600 000 m) and an exact copy of it moved by a
// known transform: the solver must undo the motion, and the result, mapped back from the
// network frame, must hold at georeferenced magnitudes.
TEST(Iclk, RecoversAKnownMotionAtUtmCoordinates) {
  sim::SceneSettings s;
  s.size_m = 40;
  s.make_photo = false;
  s.seed = 5;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  const cloud::PointCloud target = sim::MakeScene(s).lidar;
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  for (double deg : {3.0, 10.0}) {
    cloud::PointCloud source = target;
    const Eigen::Matrix4d motion =
        cloud::RigidAboutPivot(Eigen::Vector3d(0.1, 0.2, 1), deg * M_PI / 180,
                               cloud::Centroid(target), Eigen::Vector3d(0.3, -0.2, 0.1));
    cloud::TransformInPlace(source, motion);
    const IclkResult r = RegisterIclk(m, source, target);
    const Eigen::Matrix4d truth = motion.inverse();
    EXPECT_TRUE(r.converged);
    EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.05) << deg;
    EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.01) << deg;
    EXPECT_LT(r.mismatch_final, 0.1 * r.mismatch_initial);
    for (std::size_t k = 1; k < r.mismatch.size(); ++k) EXPECT_LE(r.mismatch[k], r.mismatch[k - 1]);
    // Applied in float64 to the georeferenced source, the transform puts each point back.
    const Eigen::Vector3d back =
        r.transform.topLeftCorner<3, 3>() * source.xyz[0] + r.transform.topRightCorner<3, 1>();
    EXPECT_LT((back - target.xyz[0]).norm(), 0.02);
  }
}

// An exact copy of a generated tile at UTM-sized coordinates, moved by a known motion, undone
// by a fresh model's IC-LK.
IclkResult UndoMotionOfExactCopy(const model::ModelConfig& config, double deg,
                                 const Eigen::Vector3d& shift, const IclkSettings& settings = {}) {
  sim::SceneSettings s;
  s.size_m = 40;
  s.make_photo = false;
  s.seed = 5;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  const cloud::PointCloud target = sim::MakeScene(s).lidar;
  const model::Model m = model::Model::Create(config, 4);
  cloud::PointCloud source = target;
  const Eigen::Matrix4d motion = cloud::RigidAboutPivot(
      Eigen::Vector3d(0.1, 0.2, 1), deg * M_PI / 180, cloud::Centroid(target), shift);
  cloud::TransformInPlace(source, motion);
  const IclkResult r = RegisterIclk(m, source, target, Eigen::Matrix4d::Identity(), settings);
  const Eigen::Matrix4d truth = motion.inverse();
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.5);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.1);
  EXPECT_LT(r.mismatch_final, 0.5 * r.mismatch_initial);
  const IclkResult still = RegisterIclk(m, target, target, Eigen::Matrix4d::Identity(), settings);
  EXPECT_LT(still.mismatch_initial, 1e-5);  // float rounding of a batch of one
  EXPECT_TRUE(still.converged);
  return r;
}

// Anchored comparison (issue 12): the source is regrouped around the target's centres at every
// evaluation, so at the true pose an exact copy gives the target's very patches (mismatch 0)
// and the solve must still undo a small motion with the regrouping in the loop.
TEST(Iclk, AnchoredSolveUndoesAMotionOfAnExactCopy) {
  model::ModelConfig config = model::ModelConfig::Preset("small");
  config.centres = "anchored";
  const IclkResult r = UndoMotionOfExactCopy(config, 2, Eigen::Vector3d(0.2, -0.1, 0.05));
  for (std::size_t k = 1; k < r.mismatch.size(); ++k) EXPECT_LE(r.mismatch[k], r.mismatch[k - 1]);
}

// The LiDAR of a generated 40 m tile at the origin.
cloud::PointCloud LidarTile(uint64_t seed) {
  sim::SceneSettings s;
  s.size_m = 40;
  s.make_photo = false;
  s.seed = seed;
  return sim::MakeScene(s).lidar;
}

// Soft anchored patches (issue 12): a point fading in or out at the radius changes the
// token continuously, so the regrouped feature has no jumps along a slow shift, where KNN
// regrouping jumps at every change of membership.
TEST(Iclk, SoftPatchesMakeTheRegroupedFeatureContinuous) {
  const cloud::PointCloud scene = LidarTile(6);
  const Eigen::Vector3d c = cloud::Centroid(scene);
  patch::Points block;
  for (std::size_t i = 0; i < scene.size(); i += 4)
    block.push_back(((scene.xyz[i] - c) / 20.0).cast<float>());
  model::ModelConfig soft = model::ModelConfig::Preset("small");
  soft.centres = "anchored";
  soft.grouping = "soft";
  soft.levels = 2;
  soft.group_size = 32;  // holds every point within 2.5 spacings: no member cut by rank
  model::ModelConfig knn = soft;
  knn.grouping = "knn";
  knn.levels = 1;
  const model::Model ms = model::Model::Create(soft, 2), mk = model::Model::Create(knn, 2);
  const patch::GroupSettings g = ms.Grouping();
  const auto centres = patch::FpsCentres(block, g.groups);
  const auto levels = patch::SoftLevels(block, g.input_points, g.levels, g.soft_radius);
  ASSERT_EQ(levels.size(), 2u);
  // Largest step between neighbouring shifts over the median step: ~1 for a smooth curve.
  auto roughness = [&](const model::Model& m, bool use_soft) {
    std::vector<patch::PatchSet> sets;
    for (int k = 0; k <= 100; ++k) {
      const Eigen::Vector3f t(0.002f * static_cast<float>(k), 0.0005f * static_cast<float>(k), 0);
      patch::Points moved = levels[1].pool;
      for (auto& p : moved) p += t;
      sets.push_back(use_soft ? patch::SoftGroup(moved, centres, g.group_size, levels[1].radius)
                              : patch::GroupAround(moved, centres, mk.Grouping()));
    }
    const auto f = m.CompareFeatures(sets);
    std::vector<double> steps;
    for (std::size_t k = 1; k < f.size(); ++k) steps.push_back((f[k] - f[k - 1]).norm());
    std::vector<double> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    return *std::max_element(steps.begin(), steps.end()) / sorted[sorted.size() / 2];
  };
  const double smooth = roughness(ms, true), jumpy = roughness(mk, false);
  EXPECT_LT(smooth, 3.0);
  EXPECT_GT(jumpy, 2 * smooth) << smooth;
}

// A soft, two-level anchored model undoes a motion of an exact copy, coarse to fine (the
// default) and on its finest level alone.
TEST(Iclk, SoftAnchoredSolveUndoesAMotionOfAnExactCopy) {
  model::ModelConfig config = model::ModelConfig::Preset("small");
  config.centres = "anchored";
  config.grouping = "soft";
  config.levels = 2;
  const Eigen::Vector3d shift(0.4, -0.2, 0.05);
  UndoMotionOfExactCopy(config, 3, shift);
  IclkSettings finest;
  finest.levels = 1;
  const IclkResult one = UndoMotionOfExactCopy(config, 3, shift, finest);
  const IclkResult all = UndoMotionOfExactCopy(config, 3, shift);
  ASSERT_TRUE(all.iterations != one.iterations || !all.transform.isApprox(one.transform, 1e-9));
  // A model that asks to be solved on its finest level is solved so (the same run), unless the
  // settings name the levels.
  const auto same = [](const IclkResult& a, const IclkResult& b) {
    return (a.transform.array() == b.transform.array()).all() && a.iterations == b.iterations;
  };
  config.solve_levels = 1;
  EXPECT_TRUE(same(UndoMotionOfExactCopy(config, 3, shift), one));
  IclkSettings both;
  both.levels = 2;
  EXPECT_TRUE(same(UndoMotionOfExactCopy(config, 3, shift, both), all));
}

// Coverage masking (issue 12): a roof the source lacks (20 m beyond the common part) is left
// out of a soft solve. Every point of both clouds is in the pool, so at the truth the tokens
// they share are identical: masked, the mismatch is zero and the solve stays there; unmasked,
// the roof's tokens count. Tokens are made independent by a shared-MLP integrator (a
// transformer's attention would carry some of the roof into every token).
TEST(Iclk, TokensTheSourceDoesNotCoverAreLeftOut) {
  const cloud::PointCloud scene = LidarTile(5);
  cloud::PointCloud source;
  for (std::size_t i = 0; i < scene.size() && source.size() < 300; i += scene.size() / 300)
    source.xyz.push_back(scene.xyz[i]);
  cloud::PointCloud target = source;
  const cloud::Bounds b = source.ComputeBounds();
  for (int i = 0; i < 12; ++i) {
    for (int k = 0; k < 12; ++k)
      target.xyz.emplace_back(b.max.x() + 20 + 0.5 * i, b.min.y() + 0.5 * k, b.max.z() + 5);
  }
  model::ModelConfig config = model::ModelConfig::Preset("small");
  config.centres = "anchored";
  config.grouping = "soft";
  config.levels = 1;
  config.integrator = "smlp";
  ASSERT_GT(config.input_points, static_cast<int>(target.size()));  // pools hold every point
  const model::Model m = model::Model::Create(config, 4);
  IclkSettings masked, unmasked;
  unmasked.min_coverage = 0;
  ASSERT_GT(masked.min_coverage, 0);  // the default masks
  const Eigen::Matrix4d id = Eigen::Matrix4d::Identity();
  const Eigen::Vector3d at = cloud::Centroid(source);
  const IclkResult rm = RegisterIclk(m, source, target, id, masked);
  const IclkResult ru = RegisterIclk(m, source, target, id, unmasked);
  EXPECT_LT(eval::TranslationErrorM(rm.transform, id, at), 1e-3);
  EXPECT_LT(rm.mismatch_initial, 1e-5);
  EXPECT_GT(ru.mismatch_initial, 1e-2);
}

TEST(Iclk, StartingAtTheTruthStaysThere) {
  sim::SceneSettings s;
  s.size_m = 40;
  s.make_photo = false;
  const cloud::PointCloud target = sim::MakeScene(s).lidar;
  const model::Model m = model::Model::Create(model::ModelConfig::Preset("small"), 4);
  const IclkResult r = RegisterIclk(m, target, target);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, Eigen::Matrix4d::Identity()), 1e-3);
  EXPECT_LT(
      eval::TranslationErrorM(r.transform, Eigen::Matrix4d::Identity(), cloud::Centroid(target)),
      1e-3);
  cloud::PointCloud tiny;
  tiny.xyz.assign(5, Eigen::Vector3d::Zero());
  EXPECT_THROW(RegisterIclk(m, tiny, target), std::invalid_argument);
}

// Tiles solved side by side (one thread each) give what they give one by one, in the tiles'
// order, and a lone tile's passes spread over threads give what one thread gives: every pass
// runs on an OpenMP team of one, so the figures do not depend on the threads. A check that
// throws stops the solve with its error.
TEST(Iclk, TilesSideBySideEqualTilesOneByOne) {
  model::ModelConfig config = model::ModelConfig::Preset("small");
  config.centres = "anchored";
  config.grouping = "soft";
  config.levels = 2;
  const std::shared_ptr<const LearnedSolver> solver =
      MakeLearnedSolver(model::Model::Create(config, 4));
  std::vector<TilePair> tiles;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const cloud::PointCloud target = LidarTile(seed);
    cloud::PointCloud source = target;
    cloud::TransformInPlace(source, cloud::RigidAboutPivot(Eigen::Vector3d(0, 0, 1), 0.02 * seed,
                                                           cloud::Centroid(target),
                                                           Eigen::Vector3d(0.3, -0.1 * seed, 0)));
    tiles.push_back({source, target});
  }
  const TileMaker make = [&](std::size_t i) { return tiles[i]; };
  const IclkSettings settings;
  const std::vector<IclkResult> apart = solver->SolveTiles(tiles.size(), make, settings, 2);
  ASSERT_EQ(apart.size(), tiles.size());
  IclkSettings spread = settings, single = settings;
  spread.threads = 2;
  single.threads = 1;
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    const auto& [source, target] = tiles[i];
    const IclkResult alone = solver->Solve(source, target, Eigen::Matrix4d::Identity(), spread);
    EXPECT_GT(alone.iterations, 0);
    EXPECT_EQ(apart[i].iterations, alone.iterations) << "tile " << i;
    EXPECT_EQ(apart[i].transform, alone.transform) << "tile " << i;
    EXPECT_EQ(solver->Solve(source, target, Eigen::Matrix4d::Identity(), single).transform,
              alone.transform)
        << "tile " << i;
  }
  std::atomic<int> checked{0};
  EXPECT_THROW(solver->SolveTiles(tiles.size(), make, settings, 2,
                                  [&] {
                                    if (++checked == 2) throw std::runtime_error("cancelled");
                                  }),
               std::runtime_error);
}

}  // namespace
}  // namespace lprnet::solve
