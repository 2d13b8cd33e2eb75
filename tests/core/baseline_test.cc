// The classical comparison methods behind solve::RunBaseline.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/solve/baselines.h"
#include "test_util.h"

namespace lprnet::solve {
namespace {

class Baselines : public ::testing::TestWithParam<Baseline> {};

// Every comparison method recovers a small known motion of a generated scene at UTM magnitude.
TEST_P(Baselines, RecoversASmallKnownMotionInTheIterationsItReports) {
  const lprnet::testing::KnownPair m =
      lprnet::testing::MovedScene(1.5, Eigen::Vector3d(0.6, -0.4, 0.2));
  const cloud::PointCloud& source = m.source;
  BaselineSettings settings;
  settings.iterations = 400;  // room to stop on their own convergence tests
  const BaselineResult r =
      RunBaseline(GetParam(), source, m.target, Eigen::Matrix4d::Identity(), settings);
  const Eigen::Matrix4d& truth = m.truth;
  // FPFH + RANSAC is a global initialiser on a 1.5 m grid (ICP follows it in the pipeline).
  const bool global = GetParam() == Baseline::kFpfhRansac;
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), global ? 3.0 : 0.5)
      << BaselineName(GetParam());
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)),
            global ? 1.5 : 0.25)
      << BaselineName(GetParam());
  EXPECT_TRUE(r.converged) << BaselineName(GetParam());
  EXPECT_GT(r.iterations, 0);
  // The count is what ran, not the configured maximum (RANSAC alone always runs all its draws).
  if (!global) {
    EXPECT_LT(r.iterations, settings.iterations) << BaselineName(GetParam());
  }
}

INSTANTIATE_TEST_SUITE_P(All, Baselines,
                         ::testing::Values(Baseline::kIcp, Baseline::kIcpPlane, Baseline::kGicp,
                                           Baseline::kNdt, Baseline::kFpfhRansac,
                                           Baseline::kRobustIcp),
                         [](const auto& param_info) {
                           std::string n = BaselineName(param_info.param);
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

TEST(Baselines, TooFewPointsIsAClearError) {
  cloud::PointCloud a;
  a.xyz.assign(200, Eigen::Vector3d::Zero());  // one voxel
  EXPECT_THROW(RunBaseline(Baseline::kIcp, a, a, Eigen::Matrix4d::Identity()),
               std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::solve
