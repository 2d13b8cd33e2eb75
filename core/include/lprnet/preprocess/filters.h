// Point filters (voxel grid and statistical outliers through PCL), crop to the overlap of two
// footprints, and tiling into blocks (the paper's regions).
#pragma once

#include <cstddef>
#include <vector>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::preprocess {

/// Voxel-grid downsampling through PCL: one centroid per occupied voxel of edge `leaf`
/// (attributes are dropped: the points are new). Computed on centred coordinates.
cloud::PointCloud VoxelDownsample(const cloud::PointCloud& cloud, double leaf);

/// The highest point of each `cell` x `cell` column (its attributes kept): what a camera sees
/// of a LiDAR cloud, to compare a photogrammetric surface model like with like.
cloud::PointCloud UpperSurface(const cloud::PointCloud& cloud, double cell);

/// PCL's statistical outlier removal: true for points whose mean distance to their mean_k
/// neighbours is within stddev_mul standard deviations of the cloud's mean.
std::vector<bool> StatisticalInlierMask(const cloud::PointCloud& cloud, int mean_k = 8,
                                        double stddev_mul = 2.0);

/// Footprint overlap on a 2D occupancy grid.
struct OverlapSettings {
  double cell = 5.0;     ///< Occupancy cell edge (m).
  int dilate_cells = 1;  ///< Grow the common footprint by this many cells (misalignment margin).
};

/// Keeps in both clouds only the points over cells both footprints cover (grown by the margin);
/// unlike a bounding-box intersection this follows L-shaped or diagonal strips.
void CropToOverlap(cloud::PointCloud& a, cloud::PointCloud& b,
                   const OverlapSettings& settings = {});

/// Tiling: by tile size or by tile count, with optional overlap.
struct TileSettings {
  double size = 0;     ///< Tile edge (m); used when > 0.
  int count_x = 2;     ///< Otherwise split the area into count_x x count_y tiles
  int count_y = 2;     ///< (the paper uses four regions per scene).
  double overlap = 0;  ///< Each tile grows by this much on every side.
};

/// One tile's rectangle: its core cell plus the overlap margin.
struct TileRect {
  int ix = 0, iy = 0;
  double xmin = 0, ymin = 0, xmax = 0, ymax = 0;
};

/// The tile grid over an area (x/y of `area` only).
std::vector<TileRect> MakeTileGrid(const cloud::Bounds& area, const TileSettings& settings);

/// Indices of the points inside each tile (a point may lie in several when tiles overlap).
std::vector<std::vector<std::size_t>> AssignToTiles(const cloud::PointCloud& cloud,
                                                    const std::vector<TileRect>& tiles);

/// The points of `indices`, with their attributes.
cloud::PointCloud Subset(const cloud::PointCloud& cloud, const std::vector<std::size_t>& indices);

}  // namespace lprnet::preprocess
