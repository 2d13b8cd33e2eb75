// Coordinate unification of a source / target pair: one CRS, metres.
#pragma once

#include <string>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::preprocess {

/// How to bring two clouds into one frame.
struct UnifySettings {
  std::string source_crs;  ///< Overrides the source file's CRS ("EPSG:n", WKT); "" = file's.
  std::string target_crs;  ///< Overrides the target file's CRS.
  bool force = false;      ///< Accept a missing CRS on one side (coordinates taken as they are).
};

/// Metres per coordinate unit, horizontally and vertically.
struct UnitScale {
  double horizontal = 1.0;
  double vertical = 1.0;
};

/// What UnifyCrs did.
struct UnifyReport {
  bool reprojected = false;  ///< The source was reprojected into the target's CRS.
  UnitScale target_units;    ///< Units of the target's CRS, to map results back.
  std::string crs;           ///< The common CRS (target's), "" when both had none.
};

/// Reprojects the source into the target's CRS with PROJ when they differ, then scales both to
/// metres (feet, US survey feet ...). Throws std::invalid_argument when exactly one side has
/// no CRS and settings.force is false.
UnifyReport UnifyCrs(cloud::PointCloud& source, cloud::PointCloud& target,
                     const UnifySettings& settings = {});

/// Scales coordinates to metres by the cloud's CRS units; returns the factors used. The CRS
/// record is kept, its units set to metres.
UnitScale ToMetres(cloud::PointCloud& cloud);

/// Inverse of ToMetres: back to the given units (e.g. a report's target_units).
void FromMetres(cloud::PointCloud& cloud, const UnitScale& units);

/// Bounds on coordinates after conversion to metres. No survey reaches them, and a raster or a
/// float32 frame built from coordinates beyond them would not fit.
struct CoordinateLimits {
  double max_abs_m = 1e8;     ///< |x|, |y|, |z| (projected CRSs stay below 2e7 m).
  double max_extent_m = 2e5;  ///< Widest side of one cloud's box (200 km).
};

/// Throws std::invalid_argument naming the cloud (`name`) and its first point that is not
/// finite or lies beyond max_abs_m, or the extent when it exceeds max_extent_m.
void CheckCoordinates(const cloud::PointCloud& cloud, const std::string& name,
                      const CoordinateLimits& limits = {});

/// A transform found in metres expressed in the given units: S^-1 T S.
Eigen::Matrix4d TransformFromMetres(const Eigen::Matrix4d& transform, const UnitScale& units);

}  // namespace lprnet::preprocess
