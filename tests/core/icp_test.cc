// The chain's trimmed ICP: the metric, convergence and precision at UTM magnitudes.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <random>

#include "common/centred_kdtree.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/solve/icp.h"
#include "test_util.h"

namespace lprnet::solve {
namespace {

// Above a million points the tree is a forest of x slabs built in parallel: its nearest and k
// nearest points are still exactly the brute force's, near slab edges too.
TEST(KdTree, AForestOfSlabsAnswersAsOneTree) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  cloud::PointCloud c;
  const std::size_t n = detail::CentredKdTree::kForestPoints + 200000;
  for (std::size_t i = 0; i < n; ++i)
    c.xyz.emplace_back(500000 + 1000 * u(rng), 5.8e6 + 1000 * u(rng), 100 + 30 * u(rng));
  const detail::CentredKdTree tree(c);
  ASSERT_EQ(tree.size(), n);
  std::vector<uint32_t> index;
  std::vector<float> squared;
  for (int q = 0; q < 60; ++q) {
    // Half the queries at a random place, half where slabs meet (x of a quantile).
    const Eigen::Vector3d p(q % 2 ? 1000 * u(rng) : 1000.0 * (q % 8) / 8, 1000 * u(rng),
                            30 * u(rng));
    const Eigen::Vector3d centred = p + Eigen::Vector3d(500000, 5.8e6, 100) - tree.origin();
    std::vector<std::pair<double, std::size_t>> brute(n);
    for (std::size_t i = 0; i < n; ++i) brute[i] = {(tree.Centred(i) - centred).squaredNorm(), i};
    std::partial_sort(brute.begin(), brute.begin() + 8, brute.end());
    std::size_t nearest;
    float d;
    ASSERT_TRUE(tree.NearestCentred(centred, &nearest, &d));
    EXPECT_EQ(nearest, brute[0].second) << q;
    ASSERT_EQ(tree.KNearestCentred(centred, 8, &index, &squared), 8u);
    for (int k = 0; k < 8; ++k) {
      EXPECT_EQ(index[k], brute[k].second) << q << " " << k;
      EXPECT_NEAR(squared[k], brute[k].first, 1e-3 * (1 + brute[k].first));
    }
  }
}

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
  s.metric = IcpMetric::kPlane;
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  const IcpResult plane = RefineIcp(p.source, p.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_LT(eval::RotationErrorDeg(plane.transform, p.truth), 0.05);
  EXPECT_LT(eval::TranslationErrorM(plane.transform, p.truth, pivot), 0.03);
  // Point-to-point matches each point to its lattice neighbour and stays a line away.
  s.metric = IcpMetric::kPoint;
  const IcpResult point = RefineIcp(p.source, p.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_GT(eval::TranslationErrorM(point.transform, p.truth, pivot), 0.1);
}

TEST(Icp, PointToPlaneRecoversAKnownMotionAtUtmCoordinates) {
  const lprnet::testing::KnownPair m =
      lprnet::testing::MovedScene(3.0, Eigen::Vector3d(1.2, -0.8, 0.3));
  IcpSettings settings;
  settings.metric = IcpMetric::kPlane;
  const IcpResult r = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), settings);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, m.truth), 0.05);
  EXPECT_LT(eval::TranslationErrorM(r.transform, m.truth, cloud::Centroid(m.source)), 0.02);
}

// Similarity (issue 13): a source 3 000 ppm too large, moved; with the scale solved ICP
// undoes scale and motion, rigid ICP keeps the scale at exactly 1 and leaves metres of
// mismatch at the tile's edges.
TEST(Icp, SimilarityRecoversAScaleError) {
  lprnet::testing::KnownPair m = lprnet::testing::MovedScene(1.0, Eigen::Vector3d(0.3, -0.2, 0.1));
  const Eigen::Vector3d c = cloud::Centroid(m.source);
  Eigen::Matrix4d scaling = Eigen::Matrix4d::Identity();
  scaling.topLeftCorner<3, 3>() *= 1.003;
  scaling.topRightCorner<3, 1>() = (1 - 1.003) * c;
  cloud::TransformInPlace(m.source, scaling);
  m.truth = m.truth * scaling.inverse();
  IcpSettings s;
  s.estimate_scale = true;
  const IcpResult r = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_NEAR(eval::ScaleOf(r.transform), 1 / 1.003, 100e-6);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, m.truth), 0.05);
  EXPECT_LT(eval::TranslationErrorM(r.transform, m.truth, c), 0.02);
  // Point-to-point takes the same bounded scale step.
  IcpSettings point = s;
  point.metric = IcpMetric::kPoint;
  const IcpResult p = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), point);
  EXPECT_NEAR(eval::ScaleOf(p.transform), 1 / 1.003, 100e-6);
  EXPECT_LT(eval::TranslationErrorM(p.transform, m.truth, c), 0.02);
  s.estimate_scale = false;
  const IcpResult rigid = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_NEAR(eval::ScaleOf(rigid.transform), 1.0, 1e-12);
  EXPECT_GT(rigid.rmse_m, r.rmse_m);
}

// The scale's pairs count by how well they match (issue 13): a fifth of the source points sit
// 0.3 m nearer the centre than their twins (like a blurred edge's matches, all pulling one way).
// Counted alike, the trimmed pairs that remain fit a scale ~1 000 ppm off; weighted by their
// distance against the median pair's, the scale is the twins'.
TEST(Icp, TheScaleDiscountsPairsThatAreNotTheSamePoint) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.01);
  const Eigen::Vector3d origin(500000, 5800000, 40), centre(30, 30, 10);
  cloud::PointCloud target, source;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d p(60 * u(rng), 60 * u(rng), 20 * u(rng));
    target.xyz.push_back(origin + p);
    Eigen::Vector3d q = p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (i % 5 == 0) {
      Eigen::Vector3d radial = p - centre;
      radial.z() = 0;
      q -= 0.3 * radial.normalized();
    }
    source.xyz.push_back(origin + centre + 1.002 * (q - centre));
  }
  IcpSettings s;
  s.metric = IcpMetric::kPoint;
  s.max_distance_m = {1.0, 0.5};
  s.scale_gate_m = 1.0;
  s.estimate_scale = true;
  const IcpResult r = RefineIcp(source, target, Eigen::Matrix4d::Identity(), s);
  EXPECT_NEAR(eval::ScaleOf(r.transform), 1 / 1.002, 100e-6);
}

TEST(Icp, ConvergedMeansThePoseSettledNotTheIterationCap) {
  const lprnet::testing::KnownPair m =
      lprnet::testing::MovedScene(3.0, Eigen::Vector3d(1.2, -0.8, 0.3));
  IcpSettings s;
  const IcpResult settled = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_TRUE(settled.converged);
  EXPECT_GT(settled.iterations, 0);
  s.iterations_per_stage = 1;  // every gate ends on its cap before the pose settles
  const IcpResult capped = RefineIcp(m.source, m.target, Eigen::Matrix4d::Identity(), s);
  EXPECT_FALSE(capped.converged);
  EXPECT_EQ(capped.iterations, static_cast<int>(s.max_distance_m.size()));
}

// Rolling terrain of `edge` metres a side on a 4 m grid at UTM magnitude, and a copy of it moved
// by a small rigid motion: the truth maps the copy back.
lprnet::testing::KnownPair RollingTerrain(double edge) {
  lprnet::testing::KnownPair p;
  const Eigen::Vector3d origin(500000, 5800000, 40);
  for (double x = 0; x <= edge; x += 4) {
    for (double y = 0; y <= edge; y += 4) {
      const double z = 3 * std::sin(x / 40) * std::cos(y / 55) + 2 * std::sin((x + y) / 23);
      p.target.xyz.push_back(origin + Eigen::Vector3d(x, y, z));
    }
  }
  p.source = p.target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.2, 0.1, 1).normalized(), 0.05 * M_PI / 180,
                             cloud::Centroid(p.target), Eigen::Vector3d(0.3, -0.2, 0.1));
  cloud::TransformInPlace(p.source, motion);
  p.truth = motion.inverse();
  return p;
}

// The step's damping does not swamp a survey block's translation: an exact moved copy of smooth
// terrain settles on the truth at 200 and at 800 m (before: 0.026 and 0.23 m off, iteration caps).
TEST(Icp, AWideBlockOfSmoothTerrainSettlesOnTheTruth) {
  IcpSettings s;
  s.max_distance_m = {2.0, 1.0, 0.5};
  for (double edge : {200.0, 800.0}) {
    const lprnet::testing::KnownPair block = RollingTerrain(edge);
    const IcpResult r = RefineIcp(block.source, block.target, Eigen::Matrix4d::Identity(), s);
    EXPECT_TRUE(r.converged) << edge << " m";
    EXPECT_LT(eval::TranslationErrorM(r.transform, block.truth, cloud::Centroid(block.source)),
              0.01)
        << edge << " m";
  }
}

// On a block a gate stops once the fit stops improving (block_patience): with 5 cm of noise on
// the moved copy, fewer iterations than the 2 mm bound alone and the same pose within 5 mm.
TEST(Icp, ABlockStopsWhenItsFitStopsImproving) {
  lprnet::testing::KnownPair block = RollingTerrain(800);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 0.05);
  for (auto& p : block.source.xyz) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  const Eigen::Vector3d c = cloud::Centroid(block.source);
  IcpSettings s;
  IcpSettings bound = s;
  bound.block_patience = 0;
  const IcpResult patient = RefineIcp(block.source, block.target, Eigen::Matrix4d::Identity(), s);
  const IcpResult bounded =
      RefineIcp(block.source, block.target, Eigen::Matrix4d::Identity(), bound);
  EXPECT_LT(patient.iterations, bounded.iterations);
  EXPECT_LT(eval::TranslationErrorM(patient.transform, block.truth, c), 0.02);
  EXPECT_LT(eval::TranslationErrorM(patient.transform, bounded.transform, c), 0.005);
  // A tile is not a block: its gates run to the 2 mm bound either way.
  lprnet::testing::KnownPair tile = RollingTerrain(200);
  const IcpResult a = RefineIcp(tile.source, tile.target, Eigen::Matrix4d::Identity(), s);
  const IcpResult b = RefineIcp(tile.source, tile.target, Eigen::Matrix4d::Identity(), bound);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_TRUE(a.transform == b.transform);
}

}  // namespace
}  // namespace lprnet::solve

namespace lprnet::solve {
namespace {

// Points on the faces x = 0, y = 0, z = 0 of a corner (any subset), at UTM magnitude.
cloud::PointCloud Faces(bool x, bool y, bool z) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.5, 20);
  std::normal_distribution<double> noise(0, 0.02);
  const Eigen::Vector3d origin(500000, 5800000, 40);
  cloud::PointCloud c;
  for (int i = 0; i < 6000; ++i) {
    const double a = u(rng), b = u(rng);
    if (z) c.xyz.push_back(origin + Eigen::Vector3d(a, b, noise(rng)));
    if (x) c.xyz.push_back(origin + Eigen::Vector3d(noise(rng), a, b));
    if (y) c.xyz.push_back(origin + Eigen::Vector3d(a, noise(rng), b));
  }
  return c;
}

TEST(Icp, ThePoseConstraintNamesWhatAPlaneLeavesFree) {
  const cloud::PointCloud plane = Faces(false, false, true);
  const PoseConstraint flat =
      ConstrainPose(plane, IcpTarget(plane, 30), Eigen::Matrix4d::Identity(), 0.5);
  EXPECT_GT(flat.pairs, 1000u);
  EXPECT_LT(flat.eigenvalues(0), 1e-3);
  EXPECT_LT(flat.plane_rmse_m, 0.05);
  // Free: shifts along x / y and the turn about z; the weakest direction is one of those.
  EXPECT_LT(std::fabs(flat.weakest(0)) + std::fabs(flat.weakest(1)) + std::fabs(flat.weakest(5)),
            0.1);
  const cloud::PointCloud corner = Faces(true, true, true);
  const PoseConstraint pinned =
      ConstrainPose(corner, IcpTarget(corner, 30), Eigen::Matrix4d::Identity(), 0.5);
  EXPECT_GT(pinned.eigenvalues(0), 0.02);
  for (int k = 1; k < 6; ++k) EXPECT_GE(pinned.eigenvalues(k), pinned.eigenvalues(k - 1));
  // Too far for any pair: nothing is pinned, and no direction is claimed.
  Eigen::Matrix4d away = Eigen::Matrix4d::Identity();
  away(2, 3) = 100;
  const PoseConstraint none = ConstrainPose(corner, IcpTarget(corner, 30), away, 0.5);
  EXPECT_EQ(none.pairs, 0u);
  EXPECT_EQ(none.eigenvalues.norm(), 0.0);
  EXPECT_EQ(none.weakest.norm(), 0.0);
}

}  // namespace
}  // namespace lprnet::solve
