// The Cloth Simulation Filter on generated and real classified LiDAR.
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>

#include "lprnet/io/crs.h"
#include "lprnet/io/formats.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/scene.h"
#include "test_util.h"

namespace lprnet::preprocess {
namespace {
std::vector<uint8_t> GroundTruth(const cloud::PointCloud& c) {
  std::vector<uint8_t> g(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) g[i] = c.classification[i] == 2;
  return g;
}

// Generated scenes (terrain, buildings up to 15 m, trees with partly penetrated crowns): CSF at
// its published defaults must label at least 98 % of points as the generator did.
TEST(Csf, LabelsGeneratedScenes) {
  for (uint64_t seed : {1, 2, 3}) {
    sim::SceneSettings s;
    s.seed = seed;
    s.make_photo = false;
    const cloud::PointCloud lidar = sim::MakeScene(s).lidar;
    const CsfResult r = ClothSimulationFilter(lidar);
    const BinaryAgreement a = CompareLabels(r.ground, GroundTruth(lidar));
    EXPECT_GE(a.accuracy, 0.98) << "seed " << seed;
    EXPECT_GE(a.kappa, 0.95) << "seed " << seed;
    EXPECT_GT(r.iterations, 1);
    EXPECT_LT(r.iterations, CsfSettings{}.iterations);
  }
}

TEST(Csf, RealClassifiedLidar) {
  // warsaw_small carries ground / vegetation classes from the Polish national survey.
  const cloud::PointCloud c = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  const CsfResult r = ClothSimulationFilter(c);
  const BinaryAgreement a = CompareLabels(r.ground, GroundTruth(c));
  EXPECT_GE(a.accuracy, 0.88);
  EXPECT_GE(a.kappa, 0.75);
}

TEST(Csf, CostFollowsParticlesNotPoints) {
  sim::SceneSettings s;
  s.make_photo = false;
  s.lidar_points = 20000;
  const CsfResult sparse = ClothSimulationFilter(sim::MakeScene(s).lidar);
  s.lidar_points = 200000;
  const CsfResult dense = ClothSimulationFilter(sim::MakeScene(s).lidar);
  // Same footprint, ten times the points: the same cloth.
  EXPECT_NEAR(static_cast<double>(dense.particles), static_cast<double>(sparse.particles),
              0.02 * sparse.particles);
}

TEST(Csf, UnitsComeFromTheCrs) {
  // The same scene stored in feet must give the same labels as in metres.
  sim::SceneSettings s;
  s.make_photo = false;
  s.lidar_points = 30000;
  cloud::PointCloud metres = sim::MakeScene(s).lidar;
  cloud::PointCloud feet = metres;
  for (auto& p : feet.xyz) p /= 0.3048;
  feet.crs.linear_unit_m = feet.crs.vertical_unit_m = 0.3048;
  EXPECT_EQ(ClothSimulationFilter(metres).ground, ClothSimulationFilter(feet).ground);
}

TEST(Csf, RejectsBadSettings) {
  cloud::PointCloud c;
  c.xyz = {{0, 0, 0}};
  CsfSettings s;
  s.rigidness = 4;
  EXPECT_THROW(ClothSimulationFilter(c, s), std::invalid_argument);
  s = {};
  s.cloth_resolution = 0;
  EXPECT_THROW(ClothSimulationFilter(c, s), std::invalid_argument);
}

TEST(Csf, AgreementKappaOfAHandCase) {
  // 6 agreements of 8; p_o = 0.75, p_e = 0.5 -> kappa 0.5.
  const BinaryAgreement a = CompareLabels({1, 1, 1, 0, 0, 0, 1, 0}, {1, 1, 1, 0, 0, 0, 0, 1});
  EXPECT_DOUBLE_EQ(a.accuracy, 0.75);
  EXPECT_DOUBLE_EQ(a.kappa, 0.5);
}

// A block-sized cloth runs on several threads; the labels must be exactly one thread's, and a
// particle budget must coarsen the cloth (the chain's ChainCsf) without losing the ground.
TEST(Csf, ThreadsAndParticleBudgetKeepTheLabels) {
  sim::SceneSettings s;
  s.seed = 4;
  s.size_m = 260;  // a 0.5 m cloth of ~275 000 particles: above the threaded size
  s.buildings = 16;
  s.trees = 160;
  s.lidar_density = 3;
  s.make_photo = false;
  const cloud::PointCloud lidar = sim::MakeScene(s).lidar;
  ::setenv("LPRNET_THREADS", "1", 1);
  const CsfResult one = ClothSimulationFilter(lidar);
  ::setenv("LPRNET_THREADS", "2", 1);
  const CsfResult two = ClothSimulationFilter(lidar);
  ::unsetenv("LPRNET_THREADS");
  EXPECT_GT(one.particles, 200000u);
  EXPECT_EQ(one.ground, two.ground);
  EXPECT_EQ(one.iterations, two.iterations);
  EXPECT_DOUBLE_EQ(one.resolution, 0.5);

  CsfSettings budget;
  budget.max_particles = 60000;
  const CsfResult coarse = ClothSimulationFilter(lidar, budget);
  EXPECT_LE(coarse.particles, 60000u);
  EXPECT_GT(coarse.resolution, 0.9);
  const BinaryAgreement a = CompareLabels(coarse.ground, GroundTruth(lidar));
  EXPECT_GE(a.accuracy, 0.97);
  EXPECT_GE(a.kappa, 0.93);

  // A bound on the spacing wins over the budget: the cloth stops at it with more particles.
  budget.coarsest_resolution = 0.8;
  const CsfResult bounded = ClothSimulationFilter(lidar, budget);
  EXPECT_DOUBLE_EQ(bounded.resolution, 0.8);
  EXPECT_GT(bounded.particles, 60000u);
  EXPECT_GE(CompareLabels(bounded.ground, GroundTruth(lidar)).kappa, 0.93);
}

}  // namespace
}  // namespace lprnet::preprocess
