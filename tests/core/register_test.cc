// The registration chain without a model: its stages, its result fields, the fused output.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <limits>
#include <utility>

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

// An exact copy moved by a known transform, through the default chain (unify, coarse, crop, CSF,
// ICP, ICP with ground) at UTM-sized coordinates: nothing may be lost to precision, and the
// result fields are measured on one set of points.
TEST(Pipeline, RecoversAKnownMotionThroughTheDefaultChain) {
  const sim::Scene scene = lprnet::testing::UtmScene(3);
  const cloud::PointCloud& target = scene.lidar;
  cloud::PointCloud source = target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.1, -0.1, 1), 0.04, cloud::Centroid(target),
                             Eigen::Vector3d(0.5, 0.3, -0.2));
  cloud::TransformInPlace(source, motion);
  const RegisterResult r = Register(source, target);
  const Eigen::Matrix4d truth = motion.inverse();
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.01);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.005);
  EXPECT_TRUE(r.converged);
  EXPECT_TRUE(r.coarse_converged);
  EXPECT_GT(r.iterations, 0);
  EXPECT_TRUE(r.tiles.empty());  // no learned stage
  EXPECT_GT(r.ground_source, 0u);
  // An exact copy: registered, every solved point sits on its twin.
  EXPECT_LT(r.rmse, 0.01);
  EXPECT_GT(r.inliers, 0.99);
  EXPECT_GT(r.rmse_initial, 5 * r.rmse);
  EXPECT_EQ(r.quality.verdict, Verdict::kGood);
  const std::vector<std::string> order = {"unify",  "coarse", "verify", "crop",
                                          "ground", "refine", "quality"};
  ASSERT_EQ(r.stage_ms.size(), order.size());
  for (std::size_t k = 0; k < order.size(); ++k) EXPECT_EQ(r.stage_ms[k].first, order[k]);

  // The fused cloud: every point of both inputs, attributes kept, in the target's CRS.
  const cloud::PointCloud fused = Fuse(source, target, r.transform);
  EXPECT_EQ(fused.size(), source.size() + target.size());
  EXPECT_EQ(fused.classification.size(), fused.size());
  EXPECT_EQ(fused.crs.epsg, 32632);
  const Eigen::Vector3d back = fused.xyz[target.size()];
  EXPECT_LT((back - target.xyz[0]).norm(), 0.01);
}

// rmse_initial is measured on the points the chain solves on, at the delivered pose: without
// refinement the pose stays the delivered one, and so must the figure.
TEST(Pipeline, BeforeAndAfterFiguresShareTheirPoints) {
  const sim::Scene scene = lprnet::testing::UtmScene(4);
  RegisterSettings s;
  s.coarse = CoarseMode::kOff;
  s.refine = false;
  const RegisterResult r = Register(scene.photo, scene.lidar, s);
  EXPECT_DOUBLE_EQ(r.rmse, r.rmse_initial);
  EXPECT_DOUBLE_EQ(r.inliers, r.inliers_initial);
  EXPECT_FALSE(r.converged);  // nothing ran that could settle
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(r.transform.isIdentity());
}

TEST(Pipeline, MostlyGroundAreasKeepTheirGround) {
  sim::SceneSettings s;
  s.size_m = 60;
  s.buildings = 0;
  s.trees = 0;
  const sim::Scene scene = sim::MakeScene(s);  // bare terrain: CSF would leave nothing
  const RegisterResult r = Register(scene.photo, scene.lidar);
  EXPECT_TRUE(r.ground_kept);
  EXPECT_EQ(r.ground_source, 0u);
}

TEST(Pipeline, TooLittleDataIsAClearError) {
  cloud::PointCloud a, b;
  a.xyz = b.xyz = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  RegisterSettings s;
  s.remove_ground = false;
  EXPECT_THROW(Register(a, b, s), std::invalid_argument);
}

// A point PCL would abort on (its NaN / Inf assertion) or a raster could not hold is refused
// with the point named, before any stage runs.
TEST(Pipeline, AbsurdCoordinatesAreRefusedNamingThePoint) {
  const sim::Scene scene = lprnet::testing::UtmScene(6);
  RegisterSettings s;
  s.method = Method::kIcp;
  s.coarse = CoarseMode::kOff;
  s.remove_ground = false;
  for (double x : {1e308, std::numeric_limits<double>::infinity(), 1e9}) {
    cloud::PointCloud source = scene.photo;
    source.xyz[7].x() = x;
    try {
      Register(source, scene.lidar, s);
      ADD_FAILURE() << x << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("source cloud's point 7"), std::string::npos)
          << e.what();
    }
  }
  cloud::PointCloud wide = scene.lidar;
  wide.xyz[0].y() += 3e5;  // within the magnitude limit, beyond one cloud's extent
  EXPECT_THROW(Register(scene.photo, wide, s), std::invalid_argument);
}

// The learned stage without a solver is refused; a classical chain never needs one.
TEST(Pipeline, OnlyTheLearnedStageNeedsAModel) {
  const sim::Scene scene = lprnet::testing::UtmScene(5);
  RegisterSettings s;
  s.learned = true;
  EXPECT_THROW(Register(scene.photo, scene.lidar, s), std::invalid_argument);
  s.learned = false;
  s.method = Method::kFmr;
  EXPECT_THROW(Register(scene.photo, scene.lidar, s), std::invalid_argument);
  for (const char* name : {"lprnet", "icp-plane", "robust-icp"})
    EXPECT_EQ(MethodName(ParseMethod(name)), std::string(name));
  EXPECT_THROW(ParseMethod("magic"), std::invalid_argument);
  EXPECT_THROW(ParseCoarseMode("height"), std::invalid_argument);
  EXPECT_EQ(ParseIcpMetric("point"), solve::IcpMetric::kPoint);
}

// A stand-in for the network that stays where it starts: the chain's tiles say what it was given.
class StayingSolver : public solve::LearnedSolver {
 public:
  std::size_t MinTilePoints() const override { return 64; }
  std::size_t MinPoints() const override { return 16; }
  solve::IclkResult Solve(const cloud::PointCloud&, const cloud::PointCloud&,
                          const Eigen::Matrix4d& initial,
                          const solve::IclkSettings&) const override {
    solve::IclkResult r;
    r.transform = initial;
    return r;
  }
};

// The chain with StayingSolver as its learned stage, coarse stage off.
RegisterSettings LearnedStaying() {
  RegisterSettings s;
  s.learned = true;
  s.coarse = CoarseMode::kOff;
  return s;
}

// Source and target points the learned stage was given, over every tile.
std::pair<std::size_t, std::size_t> TilePoints(const RegisterResult& r) {
  std::size_t source = 0, target = 0;
  for (const TileResult& t : r.tiles) source += t.source_points, target += t.target_points;
  return {source, target};
}

// --coarse fallback: a good result from the delivered (learned) start is kept without the
// search; one that is not good gets the coarse search as well, and the better is delivered.
TEST(Pipeline, TheCoarseFallbackSearchesOnlyWhenTheResultIsNotGood) {
  const sim::Scene scene = lprnet::testing::UtmScene(3);
  const cloud::PointCloud& target = scene.lidar;
  const StayingSolver solver;
  RegisterSettings s = LearnedStaying();
  s.coarse = CoarseMode::kFallback;
  EXPECT_EQ(ParseCoarseMode("fallback"), CoarseMode::kFallback);
  auto moved = [&](double yaw, const Eigen::Vector3d& shift) {
    cloud::PointCloud source = target;
    const Eigen::Matrix4d motion =
        cloud::RigidAboutPivot(Eigen::Vector3d(0, 0, 1), yaw, cloud::Centroid(target), shift);
    cloud::TransformInPlace(source, motion);
    return std::make_pair(source, Eigen::Matrix4d(motion.inverse()));
  };
  const auto [near, near_truth] = moved(0.02, Eigen::Vector3d(0.3, -0.2, 0.1));
  const RegisterResult kept = Register(near, target, s, &solver);
  EXPECT_FALSE(kept.coarse_searched);
  EXPECT_EQ(kept.quality.verdict, Verdict::kGood);
  for (const auto& stage : kept.stage_ms) EXPECT_NE(stage.first, "coarse");

  const auto [far, far_truth] = moved(40 * M_PI / 180, Eigen::Vector3d(6, -4, 0.5));
  RegisterSettings off = s;
  off.coarse = CoarseMode::kOff;
  const RegisterResult stuck = Register(far, target, off, &solver);
  ASSERT_NE(stuck.quality.verdict, Verdict::kGood);  // ICP alone from 40 deg / 7 m
  const RegisterResult searched = Register(far, target, s, &solver);
  EXPECT_TRUE(searched.coarse_searched);
  EXPECT_EQ(searched.quality.verdict, Verdict::kGood);
  EXPECT_LT(eval::RotationErrorDeg(searched.transform, far_truth), 0.1);
  EXPECT_LT(eval::TranslationErrorM(searched.transform, far_truth, cloud::Centroid(far)), 0.05);
  const bool from_the_search =
      std::any_of(searched.stage_ms.begin(), searched.stage_ms.end(),
                  [](const auto& stage) { return stage.first == "coarse"; });
  EXPECT_TRUE(from_the_search);
}

// Clouds that do not overlap as delivered leave nothing to solve from there: --coarse off says
// so, --coarse fallback searches (the real cross-source pair is delivered 380 m apart).
TEST(Pipeline, TheCoarseFallbackSearchesWhenNothingOverlapsAsDelivered) {
  const sim::Scene scene = lprnet::testing::UtmScene(3);
  const cloud::PointCloud& target = scene.lidar;
  const cloud::Bounds b = target.ComputeBounds();
  const Eigen::Vector3d shift(b.max.x() - b.min.x() + 40, 15, 3);
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0, 0, 1), 0.15, cloud::Centroid(target), shift);
  cloud::PointCloud source = target;
  cloud::TransformInPlace(source, motion);
  const Eigen::Matrix4d truth = motion.inverse();
  const StayingSolver solver;
  RegisterSettings s = LearnedStaying();
  try {
    Register(source, target, s, &solver);
    ADD_FAILURE() << "registered clouds that do not overlap, without the search";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("must overlap as delivered"), std::string::npos)
        << e.what();
  }
  s.coarse = CoarseMode::kFallback;
  const RegisterResult r = Register(source, target, s, &solver);
  EXPECT_TRUE(r.coarse_searched);
  EXPECT_EQ(r.quality.verdict, Verdict::kGood);
  EXPECT_LT(eval::RotationErrorDeg(r.transform, truth), 0.1);
  EXPECT_LT(eval::TranslationErrorM(r.transform, truth, cloud::Centroid(source)), 0.05);
  EXPECT_GT(r.ms, 0.0);
}

// The learned solve compares the clouds with their ground (issue 12: CSF cuts a surface model
// and multi-return LiDAR differently); the paper's switch gives it the non-ground points, and
// neither changes what ICP refines on.
TEST(Pipeline, TheLearnedSolveSeesTheGroundUnlessAskedNotTo) {
  const sim::Scene scene = lprnet::testing::UtmScene(8);
  const StayingSolver solver;
  RegisterSettings s = LearnedStaying();
  s.learned_target_surface_m = 0;  // the whole target: the ground alone decides its size
  auto given = [&](bool with_ground) {
    s.learned_with_ground = with_ground;
    const RegisterResult r = Register(scene.photo, scene.lidar, s, &solver);
    EXPECT_GT(r.ground_target, 0u);
    return std::make_pair(TilePoints(r), r);
  };
  const auto [all, with] = given(true);
  const auto [ng, without] = given(false);
  const auto [source_all, target_all] = all;
  const auto [source_ng, target_ng] = ng;
  EXPECT_GE(target_all, target_ng + with.ground_target / 2);
  EXPECT_GT(source_all, source_ng);
  EXPECT_TRUE(with.transform.isApprox(without.transform, 1e-9));
  EXPECT_DOUBLE_EQ(with.rmse, without.rmse);
}

// A surface-model source (no intensity, single returns) is solved against the target's upper
// surface, a LiDAR source against the whole target; ICP's result is the same either way.
TEST(Pipeline, ASurfaceModelIsSolvedAgainstTheTargetsUpperSurface) {
  const sim::Scene scene = lprnet::testing::UtmScene(8);
  const StayingSolver solver;
  RegisterSettings s = LearnedStaying();
  auto target_points = [&](const cloud::PointCloud& source, double cell) {
    s.learned_target_surface_m = cell;
    const RegisterResult r = Register(source, scene.lidar, s, &solver);
    return std::make_pair(TilePoints(r).second, r.rmse);
  };
  ASSERT_TRUE(LooksLikeSurfaceModel(scene.photo));
  const auto upper = target_points(scene.photo, 0.5), whole = target_points(scene.photo, 0);
  EXPECT_LT(upper.first, whole.first);
  EXPECT_GT(upper.first, whole.first / 10);
  EXPECT_DOUBLE_EQ(upper.second, whole.second);
  cloud::PointCloud lidar_source = scene.lidar;  // intensity and returns: not a surface model
  ASSERT_FALSE(LooksLikeSurfaceModel(lidar_source));
  EXPECT_EQ(target_points(lidar_source, 0.5).first, target_points(lidar_source, 0).first);
}

// Heterogeneous pair 2 of the benchmark (a tile of the single-strip Haus29 LiDAR, scan lattice
// 0.42 x 0.25 m): point-to-point ICP settles one scan line (0.25 m) off, point-to-plane does not.
// Both start from the same pose: the coarse stage's best peak, applied beforehand.
TEST(Pipeline, PointToPlaneIcpAvoidsTheScanLatticeOnRealData) {
  cloud::PointCloud lidar =
      io::ReadCloud(lprnet::testing::DataFile("lidar/Haus29_ID04_FWF_V13_amp.las"));
  preprocess::ToMetres(lidar);
  lidar.crs = cloud::Crs{};
  sim::SimulatedPair p = sim::SimulateHetero(BenchTile(lidar, 102, 3000), 1002);
  const solve::CoarseResult peak = solve::CoarseAlign(preprocess::VoxelDownsample(p.source, 1.0),
                                                      preprocess::VoxelDownsample(p.target, 1.0));
  cloud::TransformInPlace(p.source, peak.transform);
  const Eigen::Matrix4d gt = p.gt * peak.transform.inverse();
  const Eigen::Vector3d pivot = cloud::Centroid(p.source);
  RegisterSettings s;
  s.coarse = CoarseMode::kOff;
  s.surface_match = SurfaceMatch::kOff;  // the ICP metric alone (height matching repairs both)
  const RegisterResult plane = Register(p.source, p.target, s);
  EXPECT_LT(eval::RotationErrorDeg(plane.transform, gt), 1.0);
  EXPECT_LT(eval::TranslationErrorM(plane.transform, gt, pivot), 0.1);
  s.icp.metric = solve::IcpMetric::kPoint;
  const RegisterResult point = Register(p.source, p.target, s);
  EXPECT_GT(eval::TranslationErrorM(point.transform, gt, pivot), 0.2);
}

// A cross-source method that failed is scored as the clouds were delivered; its Markdown row
// must say so (0 % within 1 m would otherwise read as a measured registration).
TEST(Bench, AFailedCrossMethodSaysSoInItsRow) {
  BenchResult r;
  r.protocol = "cross";
  CrossRow ok;
  ok.method = "default";
  ok.within_1m = 0.65;
  CrossRow failed;
  failed.method = "icp";
  failed.error = "too few points left";
  r.cross = {ok, failed};
  const std::string md = BenchMarkdown(r);
  EXPECT_NE(md.find("| default | 65.0 %"), std::string::npos) << md;
  EXPECT_NE(md.find("| icp (failed, scored as delivered: too few points left) | 0.0 %"),
            std::string::npos)
      << md;
}

}  // namespace
}  // namespace lprnet::pipeline
