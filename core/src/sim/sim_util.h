// Building blocks shared by the simulators (internal).
#pragma once

#include <random>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/sim/pairs.h"

namespace lprnet::sim::detail {

/// Uniform direction on the unit sphere.
Eigen::Vector3d RandomUnitVector(std::mt19937_64& rng);

/// Removes exactly round(fraction * n) points as a few contiguous discs (in x/y), the way
/// occlusion removes whole areas rather than random points; returns the fraction removed.
/// origin (optional) is filtered alongside, to keep track of where points came from.
double OccludeDiscs(cloud::PointCloud& cloud, double fraction, std::mt19937_64& rng,
                    std::vector<std::size_t>* origin = nullptr, double disc_area_fraction = 0.05);

/// A photogrammetry-like version of a LiDAR cloud: top surface only, smoothed edges, uneven
/// density, holes, anisotropic noise and a few outliers. removed = fraction of points lost.
/// origin (optional) receives the LiDAR index of each output point.
cloud::PointCloud PhotogrammetryLike(const cloud::PointCloud& lidar, const HeteroProtocol& p,
                                     std::mt19937_64& rng, double* removed,
                                     std::vector<std::size_t>* origin = nullptr);

/// The surface model of SurfaceProtocol (see pairs.h).
cloud::PointCloud SurfaceModel(const cloud::PointCloud& lidar, const SurfaceProtocol& p,
                               std::mt19937_64& rng);

}  // namespace lprnet::sim::detail
