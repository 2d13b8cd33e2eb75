// Piecewise registration (issue 13): the cell grid, the blended field, the neighbours' check,
// and a bending generated block end to end against the rigid answer.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/pipeline/piecewise.h"
#include "lprnet/sim/scene.h"

namespace lprnet::pipeline {
namespace {

Eigen::Matrix4d Shift(double x, double y, double z) {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
  return t;
}

cloud::Bounds Box(double x0, double y0, double x1, double y1) {
  cloud::Bounds b;
  b.Extend({x0, y0, 0});
  b.Extend({x1, y1, 10});
  return b;
}

TEST(Piecewise, CellsOfAboutTheAskedSizeCoverTheFootprint) {
  const CellGrid g = PlanCells(Box(1000, 2000, 2030, 2390), 200, 50);
  EXPECT_EQ(g.nx, 5);
  EXPECT_EQ(g.ny, 2);
  EXPECT_DOUBLE_EQ(g.cell_x, 206);
  EXPECT_DOUBLE_EQ(g.cell_y, 195);
  EXPECT_EQ(PlanCells(Box(0, 0, 50, 50), 200, 0).nx, 1);  // smaller than a cell: one cell
  EXPECT_THROW(PlanCells(Box(0, 0, 50, 50), 0, 0), std::invalid_argument);
  EXPECT_THROW(PlanCells(Box(0, 0, 1e6, 1e6), 1, 0), std::invalid_argument);
  EXPECT_THROW(PlanCells(Box(0, 0, 1e6, 10), 1e-9, 0), std::invalid_argument);  // > INT_MAX
  // Members with the margin: a point near a border belongs to both cells.
  cloud::PointCloud c;
  c.xyz = {{1010, 2010, 0}, {1205, 2100, 0}, {1300, 2100, 0}};
  const auto m = CellMembers(c, g);
  ASSERT_EQ(m.size(), 10u);
  EXPECT_EQ(m[0].size(), 2u);  // the first point and the one 1 m past the border
  EXPECT_EQ(m[1].size(), 2u);  // that one and the third
}

TEST(Piecewise, TheFieldIsEachCellsTransformAtItsCentreAndContinuousAcrossBorders) {
  const CellGrid g = PlanCells(Box(0, 0, 300, 200), 100, 25);
  ASSERT_EQ(g.nx * g.ny, 6);
  std::vector<Eigen::Matrix4d> cells;
  for (int k = 0; k < 6; ++k)
    cells.push_back(Shift(0.1 * k, -0.05 * k, 0.3 * (k % 2)) *
                    cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.001 * k,
                                           Eigen::Vector3d(150, 100, 0), Eigen::Vector3d::Zero()));
  const CellField f(g, Eigen::Matrix4d::Identity(), cells);
  for (int k = 0; k < 6; ++k) {
    const Eigen::Vector2d c = g.Centre(k % 3, k / 3);
    const Eigen::Vector3d p(c.x(), c.y(), 12);
    EXPECT_LT((f.Apply(p) - (cells[k] * p.homogeneous()).head<3>()).norm(), 1e-9) << k;
  }
  // Along a line crossing every border and the clamped outer half-cells, no jump.
  double largest = 0;
  Eigen::Vector3d last = f.Apply({-20, 55, 5});
  for (double x = -20; x <= 320; x += 0.01) {
    const Eigen::Vector3d now = f.Apply({x, 55, 5});
    largest = std::max(largest, (now - last).norm() - 0.01);
    last = now;
  }
  EXPECT_LT(largest, 1e-4);
  // Beyond the outer centres the edge cell's transform holds.
  const Eigen::Vector3d corner(-30, -30, 3);
  EXPECT_LT((f.Apply(corner) - (cells[0] * corner.homogeneous()).head<3>()).norm(), 1e-9);
  // One transform everywhere is that transform.
  const CellField rigid(cells[4]);
  EXPECT_LT((rigid.Apply(corner) - (cells[4] * corner.homogeneous()).head<3>()).norm(), 1e-12);
}

CellSolve Solved(const Eigen::Matrix4d& t, Verdict verdict = Verdict::kGood) {
  CellSolve s;
  s.ran = true;
  s.result.transform = t;
  s.result.quality.solved = true;
  s.result.quality.verdict = verdict;
  s.result.rmse = 0.1;
  s.source_points = s.target_points = 5000;
  return s;
}

TEST(Piecewise, ACellThatDisagreesWithItsNeighboursIsRejectedAndFilledFromThem) {
  const CellGrid g = PlanCells(Box(0, 0, 300, 300), 100, 25);
  const Eigen::Matrix4d global = Shift(5, -3, 1);
  std::vector<CellSolve> solves;
  for (int k = 0; k < 9; ++k) solves.push_back(Solved(Shift(0.02 * (k % 3), 0.01 * (k / 3), 0)));
  solves[4] = Solved(Shift(3, 0, 0));  // the centre is 3 m off
  solves[8] = CellSolve{};             // a corner never ran
  solves[8].reason = "too few points";
  solves[2] = Solved(Shift(0.04, 0, 0), Verdict::kFailed);  // solved, but its verdict failed
  PiecewiseSettings s;
  PiecewiseResult r;
  CombineCells(g, global, solves, s, &r);
  ASSERT_EQ(r.cells.size(), 9u);
  EXPECT_EQ(r.cells[4].status, CellStatus::kRejected);
  EXPECT_NE(r.cells[4].reason.find("disagrees"), std::string::npos) << r.cells[4].reason;
  EXPECT_GT(r.cells[4].disagreement_m, 2.5);
  EXPECT_EQ(r.cells[8].status, CellStatus::kEmpty);
  EXPECT_EQ(r.cells[2].status, CellStatus::kRejected);
  EXPECT_EQ(r.solved, 6);
  EXPECT_EQ(r.rejected, 2);
  EXPECT_EQ(r.empty, 1);
  for (int k : {0, 1, 3, 5, 6, 7}) {
    EXPECT_EQ(r.cells[k].status, CellStatus::kSolved) << k;
    EXPECT_LT(r.cells[k].disagreement_m, 0.1) << k;
  }
  // Filled from its kept neighbours: near the smooth pattern, not 3 m off.
  const Eigen::Matrix4d want = Shift(0.02, 0.01, 0) * global;
  EXPECT_LT((r.cells[4].transform - want).norm(), 0.05);
  EXPECT_LT((r.cells[4].solved - Shift(3, 0, 0) * global).norm(), 1e-12);
  // The field is the cells' transforms at their centres.
  const Eigen::Vector2d c = g.Centre(1, 1);
  const Eigen::Vector3d p =
      (global.inverse() * Eigen::Vector3d(c.x(), c.y(), 0).homogeneous()).head<3>();
  EXPECT_LT((r.field.Apply(p) - (r.cells[4].transform * p.homogeneous()).head<3>()).norm(), 1e-9);
}

TEST(Piecewise, NothingKeptFallsBackToTheWholeBlock) {
  const CellGrid g = PlanCells(Box(0, 0, 200, 100), 100, 0);
  const Eigen::Matrix4d global = Shift(1, 2, 3);
  PiecewiseResult r;
  CombineCells(g, global, {CellSolve{}, CellSolve{}}, PiecewiseSettings{}, &r);
  EXPECT_EQ(r.empty, 2);
  for (const CellResult& c : r.cells) EXPECT_LT((c.transform - global).norm(), 1e-12);
}

// The field works in metres; files in feet are warped in feet, by the same motion.
TEST(Piecewise, TheSourceIsWarpedInItsFilesUnits) {
  PiecewiseResult r;
  r.units = {0.3048, 0.3048};
  const Eigen::Matrix4d metres =
      Shift(1.0, -0.5, 0.2) * cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), 0.01,
                                                     Eigen::Vector3d(1000, 2000, 0),
                                                     Eigen::Vector3d::Zero());
  r.field = CellField(metres);
  cloud::PointCloud source, target;
  source.xyz = {{3000, 6500, 30}, {3300, 6600, 40}};
  RegisterSettings s;
  s.unify.force = true;
  const cloud::PointCloud warped = WarpSource(source, target, r, s);
  const Eigen::Matrix4d feet = preprocess::TransformFromMetres(metres, r.units);
  for (std::size_t i = 0; i < source.size(); ++i)
    EXPECT_LT((warped.xyz[i] - (feet * source.xyz[i].homogeneous()).head<3>()).norm(), 1e-9);
  // Without --force-crs a CRS on one side only is refused.
  target.crs.epsg = 32633;
  EXPECT_THROW(WarpSource(source, target, r, RegisterSettings{}), std::invalid_argument);
}

// A similarity's whole-block solve matches a dense surface model's heights (its scale comes
// from them) although the voxel samples it runs on are too thin to be chosen automatically;
// rigid blocks, LiDAR-like or sparse sources and an explicit choice keep the chain's; the
// cells are rigid on top of the block's scale.
TEST(Piecewise, TheBlocksScaleComesFromTheWholeBlocksHeights) {
  UnifiedPair pair;
  for (int i = 0; i < 300; ++i)
    for (int j = 0; j < 300; ++j) pair.source.xyz.emplace_back(0.25 * i, 0.25 * j, 0);
  pair.target = pair.source;
  RegisterSettings chain;
  chain.transform = TransformKind::kSimilarity;
  PiecewiseSettings s = PiecewiseSettings::From(chain, 40);
  EXPECT_EQ(s.cell.transform, TransformKind::kRigid);
  EXPECT_EQ(WholeBlockSettings(pair, s).surface_match, SurfaceMatch::kOn);
  EXPECT_EQ(WholeBlockSettings(pair, s).transform, TransformKind::kSimilarity);
  PiecewiseSettings rigid = PiecewiseSettings::From({}, 40);
  EXPECT_EQ(WholeBlockSettings(pair, rigid).surface_match, SurfaceMatch::kAuto);
  PiecewiseSettings off = s;
  off.global.surface_match = SurfaceMatch::kOff;
  EXPECT_EQ(WholeBlockSettings(pair, off).surface_match, SurfaceMatch::kOff);
  UnifiedPair lidar = pair;
  lidar.source.intensity.assign(lidar.source.size(), 100);
  EXPECT_EQ(WholeBlockSettings(lidar, s).surface_match, SurfaceMatch::kAuto);
  UnifiedPair sparse;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) sparse.source.xyz.emplace_back(2.0 * i, 2.0 * j, 0);
  sparse.target = sparse.source;
  EXPECT_EQ(WholeBlockSettings(sparse, s).surface_match, SurfaceMatch::kAuto);
}

TEST(Piecewise, TheSceneBendsAsAsked) {
  sim::SceneSettings s;
  s.size_m = 1000;
  s.doming_m = 0.5;
  s.drift_deg_per_km = 0.3;
  const Eigen::Vector3d centre(s.origin_x + 500, s.origin_y + 500, 7);
  EXPECT_LT((sim::Deform(centre, s) - centre).norm(), 1e-9);
  const Eigen::Vector3d corner(s.origin_x, s.origin_y, 7);
  EXPECT_NEAR(sim::Deform(corner, s).z() - 7, 0.5, 1e-9);
  // 500 m from the centre along x, the heading has turned by 0.15 degrees.
  const Eigen::Vector3d east(s.origin_x + 1000, s.origin_y + 500, 0);
  EXPECT_NEAR(sim::Deform(east, s).y() - east.y(), 500 * std::sin(0.15 * M_PI / 180), 1e-6);
}

// A small bending block: the rigid answer leaves the bowl and the drift, the cells take them
// out; an unbent block comes out as the rigid one does.
TEST(Piecewise, ABendingBlockIsFlattenedAndAStraightOneIsLeftAsRigid) {
  const auto run = [](double doming, double drift, DsmSummary* rigid, DsmSummary* bent) {
    sim::SceneSettings s;
    s.seed = 11;
    s.size_m = 300;
    s.buildings = 12;
    s.trees = 90;
    s.lidar_density = 2;
    s.photo_density = 1.5;
    s.doming_m = doming;
    s.drift_deg_per_km = drift;
    s.misalignment = {3.0, 1.0};
    const sim::Scene scene = sim::MakeScene(s);
    PiecewiseSettings ps = PiecewiseSettings::From(RegisterSettings{}, 100);
    const PiecewiseResult r = RegisterPiecewise(scene.photo, scene.lidar, ps);
    EXPECT_TRUE(r.global.quality.solved);
    EXPECT_EQ(r.cells.size(), 9u);
    EXPECT_GE(r.solved, 8);
    *bent = SummariseDsm(WarpSource(scene.photo, scene.lidar, r, ps.global), scene.lidar, r.grid,
                         r.units);
    *rigid = SummariseDsm(WarpSource(scene.photo, scene.lidar, RigidOf(r), ps.global), scene.lidar,
                          r.grid, r.units);
  };
  DsmSummary rigid, bent;
  run(1.0, 3.0, &rigid, &bent);
  EXPECT_LT(bent.median_abs_m, rigid.median_abs_m - 0.02)
      << rigid.median_abs_m << " -> " << bent.median_abs_m;
  double worst_rigid = 0, worst_bent = 0;
  for (std::size_t k = 0; k < bent.cell_median_abs_m.size(); ++k) {
    worst_rigid = std::max(worst_rigid, rigid.cell_median_abs_m[k]);
    worst_bent = std::max(worst_bent, bent.cell_median_abs_m[k]);
  }
  EXPECT_LT(worst_bent, worst_rigid - 0.08) << worst_rigid << " -> " << worst_bent;
  run(0, 0, &rigid, &bent);
  EXPECT_LT(bent.median_abs_m, rigid.median_abs_m + 0.02)
      << rigid.median_abs_m << " -> " << bent.median_abs_m;
}

}  // namespace
}  // namespace lprnet::pipeline
