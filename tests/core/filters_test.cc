// Voxel grid, outlier removal, crop to the overlap and tiling.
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
TEST(Filters, VoxelAndOutliers) {
  cloud::PointCloud grid;
  for (int i = 0; i < 10; ++i) {
    for (int j = 0; j < 10; ++j) {
      grid.xyz.emplace_back(600000 + i * 0.1 + 0.05, 5000000 + j * 0.1 + 0.05, 10.0);
    }
  }
  EXPECT_EQ(VoxelDownsample(grid, 0.5).size(), 4u);                   // 1 m square, 0.5 m voxels
  EXPECT_THROW(VoxelDownsample(grid, 1e-18), std::invalid_argument);  // indices would overflow
  grid.xyz.emplace_back(600000.5, 5000000.5, 60.0);                   // a bird
  const std::vector<bool> keep = StatisticalInlierMask(grid, 8, 2.0);
  EXPECT_FALSE(keep.back());
  EXPECT_EQ(std::count(keep.begin(), keep.end(), true), 100);
}

TEST(Filters, CropToOverlapFollowsTheFootprint) {
  cloud::PointCloud a, b;
  for (int i = 0; i < 100; ++i) {
    a.xyz.emplace_back(i, 0.5, 0);       // a strip along x from 0 to 99
    b.xyz.emplace_back(50 + i, 0.5, 0);  // from 50 to 149
  }
  OverlapSettings s;
  s.cell = 10;
  s.dilate_cells = 0;
  CropToOverlap(a, b, s);
  EXPECT_EQ(a.size(), 50u);
  EXPECT_EQ(b.size(), 50u);
  for (const auto& p : a.xyz) EXPECT_GE(p.x(), 50);
}

TEST(Filters, TilesCoverEveryPointOnceWithoutOverlap) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0, 100);
  cloud::PointCloud c;
  for (int i = 0; i < 5000; ++i) c.xyz.emplace_back(u(rng), u(rng), 0);
  c.xyz.emplace_back(100, 100, 0);  // on the outer corner
  c.xyz.emplace_back(50, 50, 0);    // on a shared corner
  const auto tiles = MakeTileGrid(c.ComputeBounds(), TileSettings{});
  ASSERT_EQ(tiles.size(), 4u);
  const auto members = AssignToTiles(c, tiles);
  std::size_t total = 0;
  for (const auto& m : members) total += m.size();
  EXPECT_EQ(total, c.size());

  TileSettings sized;
  sized.size = 30;
  sized.overlap = 5;
  const auto small = MakeTileGrid(c.ComputeBounds(), sized);
  EXPECT_EQ(small.size(), 16u);
  std::size_t with_overlap = 0;
  for (const auto& m : AssignToTiles(c, small)) with_overlap += m.size();
  EXPECT_GT(with_overlap, c.size());
  const cloud::PointCloud first = Subset(c, AssignToTiles(c, small)[0]);
  for (const auto& p : first.xyz) EXPECT_LE(p.x(), small[0].xmax);
}

TEST(Filters, UpperSurfaceKeepsTheHighestPointOfEachColumn) {
  cloud::PointCloud c;
  c.xyz = {{500000.1, 5e6, 10}, {500000.3, 5e6, 25}, {500000.2, 5e6, 12}, {500001.1, 5e6, 11}};
  c.intensity = {1, 2, 3, 4};
  const cloud::PointCloud top = UpperSurface(c, 1.0);
  ASSERT_EQ(top.size(), 2u);
  EXPECT_EQ(top.xyz[0].z(), 25);  // the crown, not the ground under it
  EXPECT_EQ(top.intensity[0], 2);
  EXPECT_EQ(top.xyz[1].z(), 11);
  EXPECT_THROW(UpperSurface(c, 0), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::preprocess
