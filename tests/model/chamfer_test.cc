// The Chamfer-L2 reconstruction loss (Eq. 2) against brute force and Python torch.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "lprnet/model/model.h"
#include "model_impl.h"
#include "network.h"
#include "test_util.h"

namespace lprnet::model {
namespace {

// Brute force Eq. 2 for one patch pair.
double ChamferReference(const std::vector<Eigen::Vector3d>& a,
                        const std::vector<Eigen::Vector3d>& b) {
  auto one_way = [](const auto& x, const auto& y) {
    double sum = 0;
    for (const auto& p : x) {
      double best = 1e300;
      for (const auto& q : y) best = std::min(best, (p - q).squaredNorm());
      sum += best;
    }
    return sum / x.size();
  };
  return one_way(a, b) + one_way(b, a);
}

TEST(Chamfer, EqualsBruteForce) {
  std::mt19937_64 rng(1);
  std::normal_distribution<float> n(0.0f, 1.0f);
  const int m = 5, k = 7;
  torch::Tensor a = torch::empty({m, k, 3}), b = torch::empty({m, k, 3});
  double expected = 0;
  for (int i = 0; i < m; ++i) {
    std::vector<Eigen::Vector3d> pa, pb;
    for (int j = 0; j < k; ++j) {
      Eigen::Vector3d x(n(rng), n(rng), n(rng)), y(n(rng), n(rng), n(rng));
      for (int d = 0; d < 3; ++d) {
        a[i][j][d] = static_cast<float>(x[d]);
        b[i][j][d] = static_cast<float>(y[d]);
        x[d] = a[i][j][d].item<float>();
        y[d] = b[i][j][d].item<float>();
      }
      pa.push_back(x);
      pb.push_back(y);
    }
    expected += ChamferReference(pa, pb) / m;
  }
  EXPECT_NEAR(detail::ChamferL2(a, b).item<double>(), expected, 1e-5);
}

TEST(Chamfer, MatchesPythonTorch) {
  // Reference computed with Debian's python3-torch 1.13 by tests/model/chamfer_reference.py:
  // a = arange(24).reshape(2,4,3) / 10, b = a.flip(1) * 0.9 + 0.05.
  torch::Tensor a = torch::arange(24, torch::kFloat).reshape({2, 4, 3}) / 10;
  torch::Tensor b = a.flip(1) * 0.9 + 0.05;
  EXPECT_NEAR(detail::ChamferL2(a, b).item<double>(), 0.04858753, 1e-6);
}

}  // namespace
}  // namespace lprnet::model
