// SE(3) exp / log (the maps the solvers and the trainer share).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/solve/se3.h"

namespace lprnet::solve {
namespace {

Eigen::Matrix4d TwistMatrix(const Twist& xi) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m.topLeftCorner<3, 3>() = Hat(xi.head<3>());
  m.topRightCorner<3, 1>() = xi.tail<3>();
  return m;
}

TEST(Se3, ExpLogRoundTripAcrossAngles) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  for (double angle : {0.0, 1e-9, 1e-5, 1e-3, 0.3, 1.5, 3.0, M_PI - 1e-6}) {
    for (int k = 0; k < 5; ++k) {
      Twist xi;
      xi << n(rng), n(rng), n(rng), n(rng), n(rng), n(rng);
      xi.head<3>() = xi.head<3>().normalized() * angle;
      const Eigen::Matrix4d t = Exp(xi);
      const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
      EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-12);
      EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
      EXPECT_LT((Log(t) - xi).norm(), angle > 3.0 ? 1e-5 : 1e-9) << "angle " << angle;
      // Exp agrees with the axis-angle rotation of Eigen.
      if (angle > 0) {
        const Eigen::Matrix3d e =
            Eigen::AngleAxisd(angle, xi.head<3>().normalized()).toRotationMatrix();
        EXPECT_LT((e - r).norm(), 1e-12);
      }
    }
  }
}

TEST(Se3, DerivativeAtZeroIsTheTwistMatrix) {
  // Numerical differentiation: (Exp(h xi) - I) / h -> [hat(w) v; 0 0].
  Twist xi;
  xi << 0.3, -0.7, 0.2, 1.5, -0.4, 2.0;
  const double h = 1e-6;
  const Eigen::Matrix4d numeric = (Exp(h * xi) - Exp(-h * xi)) / (2 * h);
  EXPECT_LT((numeric - TwistMatrix(xi)).norm(), 1e-8);
  // And the derivative of Log at identity is the inverse map.
  Eigen::Matrix4d small = Eigen::Matrix4d::Identity() + h * TwistMatrix(xi);
  EXPECT_LT((Log(small) / h - xi).norm(), 1e-4);
}

}  // namespace
}  // namespace lprnet::solve
