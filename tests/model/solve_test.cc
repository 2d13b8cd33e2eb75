// SE(3) maps and the feature-metric IC-LK solver.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/sim/scene.h"
#include "lprnet/solve/iclk.h"
#include "lprnet/solve/se3.h"
#include "test_util.h"

namespace lprnet::solve {
namespace {

Eigen::Matrix4d TwistMatrix(const Twist& xi) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m.topLeftCorner<3, 3>() = Hat(xi.head<3>());
  m.topRightCorner<3, 1>() = xi.tail<3>();
  return m;
}

TEST(Se3, ExpLogRoundTripAcrossAngles) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  for (double angle : {0.0, 1e-9, 1e-5, 1e-3, 0.3, 1.5, 3.0, M_PI - 1e-6}) {
    for (int k = 0; k < 5; ++k) {
      Twist xi;
      xi << n(rng), n(rng), n(rng), n(rng), n(rng), n(rng);
      xi.head<3>() = xi.head<3>().normalized() * angle;
      const Eigen::Matrix4d t = Exp(xi);
      const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
      EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-12);
      EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
      EXPECT_LT((Log(t) - xi).norm(), angle > 3.0 ? 1e-5 : 1e-9) << "angle " << angle;
      // Exp agrees with the axis-angle rotation of Eigen.
      if (angle > 0) {
        const Eigen::Matrix3d e =
            Eigen::AngleAxisd(angle, xi.head<3>().normalized()).toRotationMatrix();
        EXPECT_LT((e - r).norm(), 1e-12);
      }
    }
  }
}

TEST(Se3, DerivativeAtZeroIsTheTwistMatrix) {
  // Numerical differentiation: (Exp(h xi) - I) / h -> [hat(w) v; 0 0].
  Twist xi;
  xi << 0.3, -0.7, 0.2, 1.5, -0.4, 2.0;
  const double h = 1e-6;
  const Eigen::Matrix4d numeric = (Exp(h * xi) - Exp(-h * xi)) / (2 * h);
  EXPECT_LT((numeric - TwistMatrix(xi)).norm(), 1e-8);
  // And the derivative of Log at identity is the inverse map.
  Eigen::Matrix4d small = Eigen::Matrix4d::Identity() + h * TwistMatrix(xi);
  EXPECT_LT((Log(small) / h - xi).norm(), 1e-4);
}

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

#include "lprnet/solve/baselines.h"

namespace lprnet::solve {
namespace {

// A 40 m generated scene at UTM magnitude and a copy of it moved about a tilted axis.
lprnet::testing::KnownPair MakeMovedScene(double degrees, const Eigen::Vector3d& shift) {
  sim::SceneSettings s;
  s.seed = 8;
  s.size_m = 40;
  s.make_photo = false;
  lprnet::testing::KnownPair m;
  m.target = sim::MakeScene(s).lidar;
  m.source = m.target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.2, 0.1, 1).normalized(),
                             degrees * 3.14159265358979 / 180, cloud::Centroid(m.target), shift);
  cloud::TransformInPlace(m.source, motion);
  m.truth = motion.inverse();
  return m;
}

class Baseline : public ::testing::TestWithParam<std::string> {};

// Every comparison method recovers a small known motion of a generated scene at UTM magnitude.
TEST_P(Baseline, RecoversASmallKnownMotion) {
  const lprnet::testing::KnownPair m = MakeMovedScene(1.5, Eigen::Vector3d(0.6, -0.4, 0.2));
  const cloud::PointCloud& source = m.source;
  const BaselineResult r = RunBaseline(GetParam(), source, m.target, Eigen::Matrix4d::Identity());
  const Eigen::Matrix4d& truth = m.truth;
  // FPFH + RANSAC is a global initialiser on a 1.5 m grid (ICP follows it in the pipeline).
  const bool global = GetParam() == "fpfh-ransac";
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), global ? 3.0 : 0.5) << GetParam();
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)),
            global ? 1.5 : 0.25)
      << GetParam();
  EXPECT_GT(r.iterations, 0);
}

INSTANTIATE_TEST_SUITE_P(All, Baseline, ::testing::ValuesIn(BaselineNames()),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

TEST(Baseline, UnknownMethodIsAClearError) {
  cloud::PointCloud a;
  a.xyz.assign(200, Eigen::Vector3d::Zero());
  EXPECT_THROW(RunBaseline("magic", a, a, Eigen::Matrix4d::Identity()), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::solve

#include "lprnet/solve/icp.h"

namespace lprnet::solve {
namespace {

// A regular scan lattice (0.42 m along x, 0.25 m along y, like one ALS strip) over gable-roofed
// houses at UTM magnitude; the source is the same lattice, thinned and jittered, moved by one
// scan-line spacing plus a small turn.
lprnet::testing::KnownPair MakeLatticePair() {
  const auto height = [](double x, double y) {
    double z = 0.02 * x;  // a gentle slope
    for (int h = 0; h < 9; ++h) {
      const double cx = 8 + 12 * (h % 3), cy = 8 + 12 * (h / 3);
      const double ux = std::fabs(x - cx), uy = std::fabs(y - cy);
      if (ux < 4 && uy < 3) z = std::max(z, 0.02 * x + 6 - 0.8 * (h % 2 ? ux : uy));
    }
    return z;
  };
  const Eigen::Vector3d origin(500000, 5800000, 40);
  lprnet::testing::KnownPair p;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> keep(0, 1);
  std::normal_distribution<double> jitter(0, 0.02);
  for (double y = 0; y < 40; y += 0.25) {
    for (double x = 0; x < 40; x += 0.42) {
      const Eigen::Vector3d q = origin + Eigen::Vector3d(x, y, height(x, y));
      p.target.xyz.push_back(q);
      if (keep(rng) < 0.6)
        p.source.xyz.push_back(q + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng)));
    }
  }
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.3 * 3.14159265358979 / 180,
                             cloud::Centroid(p.source), Eigen::Vector3d(0, 0.25, 0.05));
  cloud::TransformInPlace(p.source, motion);
  p.truth = motion.inverse();
  return p;
}

TEST(Icp, PointToPlaneHasNoFalseMinimumOneScanLineAway) {
  const lprnet::testing::KnownPair p = MakeLatticePair();
  IcpSettings s;
  s.max_distance_m = {1.0, 0.5, 0.3};
  s.point_to_plane = true;
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  const IcpResult plane = RefineIcp(p.source, p.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_LT(eval::RotationErrorDeg(plane.transform, p.truth), 0.05);
  EXPECT_LT(eval::TranslationErrorM(plane.transform, p.truth, pivot), 0.03);
  // Point-to-point matches each point to its lattice neighbour and stays a line away.
  s.point_to_plane = false;
  const IcpResult point = RefineIcp(p.source, p.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_GT(eval::TranslationErrorM(point.transform, p.truth, pivot), 0.1);
}

TEST(Icp, PointToPlaneRecoversAKnownMotionAtUtmCoordinates) {
  const lprnet::testing::KnownPair m = MakeMovedScene(3.0, Eigen::Vector3d(1.2, -0.8, 0.3));
  IcpSettings settings;
  settings.point_to_plane = true;
  const IcpResult r = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), settings);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, m.truth), 0.05);
  EXPECT_LT(eval::TranslationErrorM(r.transform, m.truth, cloud::Centroid(m.source)), 0.02);
}

}  // namespace
}  // namespace lprnet::solve
