// CRS unification: reprojection through PROJ, units, a CRS on one side only.
#include <gtest/gtest.h>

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
