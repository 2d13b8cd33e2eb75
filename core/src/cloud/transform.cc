#include "lprnet/cloud/transform.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>

namespace lprnet::cloud {

void TransformInPlace(PointCloud& cloud, const Eigen::Matrix4d& transform) {
  const Eigen::Matrix3d r = transform.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = transform.topRightCorner<3, 1>();
  for (auto& p : cloud.xyz) p = r * p + t;
}

Eigen::Vector3d Centroid(const PointCloud& cloud) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  if (cloud.empty()) return sum;
  // Summing offsets from the first point keeps full precision at UTM magnitudes.
  const Eigen::Vector3d base = cloud.xyz.front();
  for (const auto& p : cloud.xyz) sum += p - base;
  return base + sum / static_cast<double>(cloud.size());
}

Eigen::Matrix4d RigidAboutPivot(const Eigen::Vector3d& axis, double angle_rad,
                                const Eigen::Vector3d& pivot, const Eigen::Vector3d& translation) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(angle_rad, axis.normalized()).toRotationMatrix();
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = r;
  m.topRightCorner<3, 1>() = pivot - r * pivot + translation;
  return m;
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  if ((u * svd.matrixV().transpose()).determinant() < 0) u.col(2) *= -1;
  return u * svd.matrixV().transpose();
}

}  // namespace lprnet::cloud
