// The feature-metric IC-LK solver with a network.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/iclk.h"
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

// Anchored comparison (issue 12): the source is regrouped around the target's centres at every
// evaluation, so at the true pose an exact copy gives the target's very patches (mismatch 0)
// and the solve must still undo a small motion with the regrouping in the loop.
TEST(Iclk, AnchoredSolveUndoesAMotionOfAnExactCopy) {
  sim::SceneSettings s;
  s.size_m = 40;
  s.make_photo = false;
  s.seed = 5;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  const cloud::PointCloud target = sim::MakeScene(s).lidar;
  model::ModelConfig config = model::ModelConfig::Preset("small");
  config.centres = "anchored";
  const model::Model m = model::Model::Create(config, 4);
  cloud::PointCloud source = target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.1, 0.2, 1), 2 * M_PI / 180, cloud::Centroid(target),
                             Eigen::Vector3d(0.2, -0.1, 0.05));
  cloud::TransformInPlace(source, motion);
  const IclkResult r = RegisterIclk(m, source, target);
  const Eigen::Matrix4d truth = motion.inverse();
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.5);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.1);
  EXPECT_LT(r.mismatch_final, 0.5 * r.mismatch_initial);
  for (std::size_t k = 1; k < r.mismatch.size(); ++k) EXPECT_LE(r.mismatch[k], r.mismatch[k - 1]);
  const IclkResult still = RegisterIclk(m, target, target);
  EXPECT_LT(still.mismatch_initial, 1e-5);  // float rounding of a batch of one
  EXPECT_TRUE(still.converged);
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

}  // namespace
}  // namespace lprnet::solve
