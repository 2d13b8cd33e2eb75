// Procedural survey scene: terrain, buildings and trees, observed once by a LiDAR-like sensor
// (canopy partly penetrated, multiple returns) and once by a photogrammetry-like one (top
// surface, uneven density, misaligned by a known transform). The project's own sample data.
#pragma once

#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/sim/pairs.h"

namespace lprnet::sim {

/// What the scene contains and how densely it is observed.
struct SceneSettings {
  uint64_t seed = 1;
  double size_m = 100.0;
  double origin_x = 500000.0;  ///< South-west corner, UTM 33N-like coordinates.
  double origin_y = 5800000.0;
  int epsg = 32633;
  int buildings = 5;
  int trees = 30;
  double lidar_density = 10.0;      ///< Pulses per m^2.
  std::size_t lidar_points = 0;     ///< If > 0, the number of pulses instead of the density.
  double canopy_penetration = 0.4;  ///< Chance that a pulse into a crown also returns from ground.
  double photo_density = 8.0;       ///< Surface samples per m^2 before photogrammetric thinning.
  bool make_photo = true;
  Misalignment misalignment{10.0, 2.0};  ///< Of the photogrammetry cloud (and its scale error).
  /// A bending photogrammetry block (issue 13), applied before the misalignment: a bowl this
  /// many metres deep from the block's centre to its corners (z += M r^2 / r_corner^2) ...
  double doming_m = 0;
  /// ... and a heading that drifts along the flight lines (x): points turn about the vertical
  /// through the centre by this many degrees per km of x from the centre.
  double drift_deg_per_km = 0;
};

/// Both observations and the transform that maps photo onto lidar.
struct Scene {
  cloud::PointCloud lidar;  ///< Classified: 2 ground, 5 high vegetation, 6 building.
  cloud::PointCloud photo;  ///< RGB, no returns; misaligned.
  Eigen::Matrix4d gt = Eigen::Matrix4d::Identity();
};

/// The smooth deformation of SceneSettings (doming, drift) at a point of the block.
Eigen::Vector3d Deform(const Eigen::Vector3d& p, const SceneSettings& settings);

/// Generates the scene; the same settings always give the same clouds.
Scene MakeScene(const SceneSettings& settings = {});

}  // namespace lprnet::sim
