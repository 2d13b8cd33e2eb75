// Rigid transforms of clouds, in float64 so georeferenced coordinates keep their precision.
#pragma once

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::cloud {

/// Applies x' = R x + t (a 4x4 homogeneous transform) to every point.
void TransformInPlace(PointCloud& cloud, const Eigen::Matrix4d& transform);

/// Centroid of the coordinates (zero for an empty cloud).
Eigen::Vector3d Centroid(const PointCloud& cloud);

/// Rotation by angle_rad about the unit axis through pivot, followed by a translation.
Eigen::Matrix4d RigidAboutPivot(const Eigen::Vector3d& axis, double angle_rad,
                                const Eigen::Vector3d& pivot, const Eigen::Vector3d& translation);

/// The rotation nearest to m in the Frobenius norm (SVD, reflection removed): re-orthonormalises
/// float32 estimates and averages of rotations.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m);

}  // namespace lprnet::cloud
