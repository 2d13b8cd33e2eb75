// CRS unification: reprojection through PROJ, units, a CRS on one side only.
#include <gtest/gtest.h>

#include <random>

#include "lprnet/io/crs.h"
#include "lprnet/io/formats.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/side.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/scene.h"
#include "test_util.h"

namespace lprnet::preprocess {
namespace {
TEST(Unify, ReprojectionRoundTripThroughProj) {
  cloud::PointCloud c;
  c.xyz = {{500000.0, 5800000.0, 100.0}, {512345.678, 5812345.678, 250.5}};
  c.crs.epsg = 32633;
  io::ResolveCrs(c.crs);
  const cloud::PointCloud original = c;
  cloud::Crs utm32;
  utm32.epsg = 32632;
  io::ResolveCrs(utm32);
  io::Reproject(c, utm32);
  EXPECT_GT((c.xyz[0] - original.xyz[0]).norm(), 1000.0);  // really moved
  io::Reproject(c, original.crs);
  for (std::size_t i = 0; i < c.size(); ++i) {
    EXPECT_LT((c.xyz[i] - original.xyz[i]).norm(), 1e-3);
  }
}

TEST(Unify, ReprojectsSourceIntoTargetAndConvertsFeet) {
  cloud::PointCloud target, source;
  target.xyz = {{500000.0, 5800000.0, 100.0}};
  target.crs.epsg = 32633;
  io::ResolveCrs(target.crs);
  source = target;
  cloud::Crs utm32;
  utm32.epsg = 32632;
  io::ResolveCrs(utm32);
  io::Reproject(source, utm32);  // the same place, described in another zone
  const UnifyReport r = UnifyCrs(source, target);
  EXPECT_TRUE(r.reprojected);
  EXPECT_LT((source.xyz[0] - target.xyz[0]).norm(), 1e-3);

  // A cloud in international feet comes out in metres, and back.
  cloud::PointCloud feet = io::ReadCloud(testing::DataFile("lidar/autzen_trim.las"));
  const Eigen::Vector3d p = feet.xyz[0];
  cloud::PointCloud copy = feet;
  const UnifyReport fr = UnifyCrs(copy, feet);
  EXPECT_FALSE(fr.reprojected);
  EXPECT_DOUBLE_EQ(fr.target_units.horizontal, 0.3048);
  EXPECT_NEAR(feet.xyz[0].x(), p.x() * 0.3048, 1e-6);
  FromMetres(feet, fr.target_units);
  EXPECT_NEAR(feet.xyz[0].x(), p.x(), 1e-6);
}

TEST(Unify, MissingCrsNeedsForce) {
  cloud::PointCloud a, b;
  a.xyz = b.xyz = {{1, 2, 3}};
  a.crs.epsg = 32633;
  cloud::PointCloud a2 = a, b2 = b;
  EXPECT_THROW(UnifyCrs(a, b), std::invalid_argument);
  UnifySettings force;
  force.force = true;
  EXPECT_NO_THROW(UnifyCrs(a2, b2, force));
  cloud::PointCloud c = b, d = b;
  EXPECT_NO_THROW(UnifyCrs(c, d));  // neither has one: fine
}

}  // namespace
}  // namespace lprnet::preprocess

namespace lprnet::preprocess {
namespace {

// Several files of one side (issue 13): tiles read as one cloud in order, a tile in another CRS
// reprojected into the first's, a LAS tile far from the window skipped by its header bounds,
// folders expanded, and the refusals.
TEST(Side, TilesReadAsOneCloudFarOnesSkippedCrsUnified) {
  testing::TempDir dir;
  sim::SceneSettings s;
  s.size_m = 60;
  s.make_photo = false;
  cloud::PointCloud scene = sim::MakeScene(s).lidar;
  scene.crs.epsg = 32633;
  io::ResolveCrs(scene.crs);
  const double mid = (scene.ComputeBounds().min.x() + scene.ComputeBounds().max.x()) / 2;
  std::vector<bool> west(scene.size()), east(scene.size());
  for (std::size_t i = 0; i < scene.size(); ++i) {
    west[i] = scene.xyz[i].x() < mid;
    east[i] = !west[i];
  }
  cloud::PointCloud a = scene, b = scene;
  a.Filter(west);
  b.Filter(east);
  std::filesystem::create_directories(dir.File("tiles"));
  io::WriteCloud(dir.File("tiles/a.las"), a);
  cloud::Crs utm34;
  utm34.epsg = 32634;
  io::ResolveCrs(utm34);
  cloud::PointCloud b34 = b;
  io::Reproject(b34, utm34);
  io::WriteCloud(dir.File("tiles/b.las"), b34);
  cloud::PointCloud far = a;
  for (auto& p : far.xyz) p.x() += 5000;
  io::WriteCloud(dir.File("tiles/c_far.las"), far);
  std::ofstream(dir.File("tiles/notes.txt")) << "not a cloud\n";

  SideOptions near;
  near.window = ReadWindow(scene);
  near.window_crs = scene.crs;
  const SideRead r = ReadSide({dir.File("tiles")}, near);
  ASSERT_EQ(r.files.size(), 2u);
  EXPECT_EQ(r.skipped, std::vector<std::string>{dir.File("tiles/c_far.las")});
  ASSERT_EQ(r.cloud.size(), scene.size());
  EXPECT_TRUE(io::CrsEquivalent(r.cloud.crs, scene.crs));
  ASSERT_TRUE(r.las.has_value());
  // a's points first, then b's back in zone 33 within a millimetre (plus LAS quantisation).
  for (std::size_t i = 0; i < a.size(); i += 97)
    EXPECT_LT((r.cloud.xyz[i] - a.xyz[i]).norm(), 2e-3);
  for (std::size_t i = 0; i < b.size(); i += 97)
    EXPECT_LT((r.cloud.xyz[a.size() + i] - b.xyz[i]).norm(), 3e-3);
  // Without a window every tile is read.
  EXPECT_EQ(ReadSide({dir.File("tiles")}).files.size(), 3u);
  // Nothing near: a clear refusal; a tile without a CRS among tiles with one: refused.
  SideOptions nowhere = near;
  nowhere.window = std::array<double, 4>{0, 0, 1, 1};
  EXPECT_THROW(ReadSide({dir.File("tiles/a.las")}, nowhere), std::invalid_argument);
  cloud::PointCloud bare = b;
  bare.crs = cloud::Crs{};
  io::WriteCloud(dir.File("bare.las"), bare);
  EXPECT_THROW(ReadSide({dir.File("tiles/a.las"), dir.File("bare.las")}), std::invalid_argument);
  std::filesystem::create_directories(dir.File("empty"));
  EXPECT_THROW(ReadSide({dir.File("empty")}), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::preprocess
