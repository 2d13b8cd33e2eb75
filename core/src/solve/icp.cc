#include "lprnet/solve/icp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "../common/centred_kdtree.h"
#include "icp_tree.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::solve {
namespace {

// Unit normal of the target's local plane at point i (centred frame), computed once per point
// on demand; zero where the neighbourhood is a line or too small to say.
class LazyNormals {
 public:
  LazyNormals(const detail::CentredKdTree& tree, std::size_t n, int k)
      : tree_(tree), k_(k), normal_(n), done_(n, 0) {}
  LazyNormals(const LazyNormals&) = delete;
  const Eigen::Vector3d& At(std::size_t i) {
    if (!done_[i]) Compute(i, &index_, &squared_);
    return normal_[i];
  }
  /// Computes those of `points` not computed yet, on every core when there are many (each is
  /// independent, the same arithmetic as At); `points` is sorted and deduplicated here.
  void Ensure(std::vector<std::size_t>* points) {
    std::vector<std::size_t>& p = *points;
    p.erase(std::remove_if(p.begin(), p.end(), [&](std::size_t i) { return done_[i] != 0; }),
            p.end());
    std::sort(p.begin(), p.end());
    p.erase(std::unique(p.begin(), p.end()), p.end());
    const unsigned threads = p.size() >= 512 ? cloud::DefaultThreads() : 1;
    cloud::ParallelFor(threads, threads, [&](std::size_t part) {
      std::vector<uint32_t> index;
      std::vector<float> squared;
      for (std::size_t j = p.size() * part / threads; j < p.size() * (part + 1) / threads; ++j)
        Compute(p[j], &index, &squared);
    });
  }

 private:
  void Compute(std::size_t i, std::vector<uint32_t>* index, std::vector<float>* squared) {
    done_[i] = 1;
    normal_[i].setZero();
    const std::size_t n =
        tree_.KNearestCentred(tree_.Centred(i), static_cast<std::size_t>(k_), index, squared);
    if (n < 5) return;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t j = 0; j < n; ++j)
      mean += tree_.Centred(static_cast<std::size_t>((*index)[j]));
    mean /= static_cast<double>(n);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t j = 0; j < n; ++j) {
      const Eigen::Vector3d d = tree_.Centred(static_cast<std::size_t>((*index)[j])) - mean;
      cov += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    if (es.eigenvalues()(1) < 1e-6 * std::max(1e-12, es.eigenvalues()(2))) return;
    normal_[i] = es.eigenvectors().col(0);
  }

  const detail::CentredKdTree& tree_;
  int k_;
  std::vector<Eigen::Vector3d> normal_;
  std::vector<uint8_t> done_;  // bytes, not bits: Ensure writes them from several threads
  std::vector<uint32_t> index_;
  std::vector<float> squared_;
};

// Every stride-th point keeps at most about `max_points` of `n`.
std::size_t Stride(std::size_t n, std::size_t max_points) {
  return std::max<std::size_t>(1, n / std::max<std::size_t>(1, max_points));
}

// The nearest target point of every stride-th source point moved by (rot, trans) (centred
// frame), on every core when there are many; entries in the order of the strided points.
struct Nearest {
  std::vector<std::size_t> index;
  std::vector<float> squared;
  std::vector<uint8_t> found;
};
Nearest NearestOfStrided(const cloud::PointCloud& source, std::size_t stride,
                         const detail::CentredKdTree& tree, const Eigen::Matrix3d& rot,
                         const Eigen::Vector3d& trans) {
  const std::size_t m = (source.size() + stride - 1) / stride;
  Nearest out{std::vector<std::size_t>(m), std::vector<float>(m), std::vector<uint8_t>(m)};
  const unsigned threads = m >= 2000 ? cloud::DefaultThreads() : 1;
  cloud::ParallelFor(threads, threads, [&](std::size_t part) {
    for (std::size_t k = m * part / threads; k < m * (part + 1) / threads; ++k) {
      out.found[k] =
          tree.NearestCentred(rot * source.xyz[k * stride] + trans, &out.index[k], &out.squared[k]);
    }
  });
  return out;
}

// A sample's RMS radius beyond which PlaneStep solves as if it were this wide (metres).
constexpr double kPlaneStepRadius = 50;
// A sample whose box's diagonal exceeds this is a block: IcpSettings::block_patience.
constexpr double kBlockExtentM = 400;

// Linearised point-to-plane step (small rotation w, translation d) about the current pose,
// lightly damped so directions the planes do not constrain (flat ground) barely move. The
// damping follows the trace, whose rotation part grows with the lever arms squared: on a survey
// block it swamped the translation (800 m of smooth terrain: 58 iterations, 0.23 m off), so a
// sample wider than a tile is solved about its centroid with its lever arms scaled to a tile's
// (4 m grid test: 17 iterations, 3 mm). Tiles (every bench protocol's) are solved as before.
void PlaneStep(const std::vector<Eigen::Vector3d>& moved, const Eigen::Matrix3Xd& dst,
               const std::vector<Eigen::Vector3d>& normals, Eigen::Matrix3d* rot,
               Eigen::Vector3d* trans) {
  Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Vector3d c = Eigen::Vector3d::Zero(), mean = Eigen::Vector3d::Zero();
  double radius = 1;  // lever arms are divided by it
  for (const auto& p : moved) mean += p;
  mean /= static_cast<double>(moved.size());
  double sq = 0;
  for (const auto& p : moved) sq += (p - mean).squaredNorm();
  const double rms = std::sqrt(sq / static_cast<double>(moved.size()));
  if (rms > kPlaneStepRadius) {
    c = mean;
    radius = rms / kPlaneStepRadius;
  }
  for (std::size_t k = 0; k < moved.size(); ++k) {
    const Eigen::Vector3d& n = normals[k];
    Eigen::Matrix<double, 6, 1> j;
    j.head<3>() = (moved[k] - c).cross(n) / radius;
    j.tail<3>() = n;
    const double r = n.dot(moved[k] - dst.col(static_cast<Eigen::Index>(k)));
    h += j * j.transpose();
    g += j * r;
  }
  h.diagonal().array() += 1e-6 * h.trace() + 1e-9;
  const Eigen::Matrix<double, 6, 1> x = h.ldlt().solve(-g);
  const Eigen::Vector3d w = x.head<3>() / radius;
  const Eigen::Matrix3d dr = w.norm() > 0
                                 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                                 : Eigen::Matrix3d::Identity();
  *rot = dr * *rot;
  *trans = dr * (*trans - c) + c + x.tail<3>();
}

// The scale of the matched pairs about their centroids (Umeyama's least-squares scale on the
// point pairs, the rotation held), applied to the pose, at most `max_step` away from 1. Planes
// cannot carry it: shrinking a source towards its centroid on the ground lowers every
// point-to-plane distance. Each pair counts by a Cauchy weight of its distance about the median
// one, so that pairs which are not the same surface point (an edge blurred by the
// photogrammetry, a crown's nearest LiDAR return) pull less: of 55 strict hetero pairs 45 -> 49
// and 47 -> 49 within 100 ppm on two bench seeds (docs/BENCHMARKS.md).
void ScaleStep(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, double max_step,
               Eigen::Matrix3d* rot, Eigen::Vector3d* trans) {
  const Eigen::Matrix3Xd moved = (*rot * src).colwise() + *trans;
  const Eigen::Vector3d mc = moved.rowwise().mean(), dc = dst.rowwise().mean();
  const Eigen::Matrix3Xd a = moved.colwise() - mc, b = dst.colwise() - dc;
  const Eigen::ArrayXd dist = (b - a).colwise().norm().transpose().array();
  std::vector<double> sorted(dist.data(), dist.data() + dist.size());
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                   sorted.end());
  const double c = std::max(1e-6, sorted[sorted.size() / 2]);
  const Eigen::ArrayXd w = 1 / (1 + (dist / c).square());
  const double spread = (a.colwise().squaredNorm().transpose().array() * w).sum();
  if (!(spread > 0)) return;
  const double cross = (a.cwiseProduct(b).colwise().sum().transpose().array() * w).sum();
  const double f = 1 + std::clamp(cross / spread - 1, -max_step, max_step);
  *rot = f * *rot;
  *trans = f * (*trans - mc) + mc;
}

}  // namespace

struct IcpTarget::Impl {
  Impl(std::shared_ptr<const detail::CentredKdTree> shared, int k)
      : owner(std::move(shared)), tree(*owner), normals(tree, tree.size(), k) {}
  std::shared_ptr<const detail::CentredKdTree> owner;
  const detail::CentredKdTree& tree;
  LazyNormals normals;
};

IcpTarget::IcpTarget(const cloud::PointCloud& target, int normal_neighbours)
    : impl_(std::make_unique<Impl>(std::make_shared<const detail::CentredKdTree>(target),
                                   normal_neighbours)) {}

IcpTarget::IcpTarget(const IcpTarget& other, int normal_neighbours)
    : impl_(std::make_unique<Impl>(other.impl_->owner, normal_neighbours)) {}

IcpTarget::~IcpTarget() = default;

std::size_t IcpTarget::size() const { return impl_->tree.size(); }

struct IcpAccess {
  static IcpTarget::Impl& Of(const IcpTarget& t) { return *t.impl_; }
};

const detail::CentredKdTree& TreeOf(const IcpTarget& target) { return IcpAccess::Of(target).tree; }

double ShareWithin(const cloud::PointCloud& source, const IcpTarget& target,
                   const Eigen::Matrix4d& transform, double distance, std::size_t max_points) {
  return InliersWithin(source, target, transform, distance, max_points).share;
}

Inliers InliersWithin(const cloud::PointCloud& source, const IcpTarget& target,
                      const Eigen::Matrix4d& transform, double distance, std::size_t max_points) {
  Inliers out;
  out.rmse_m = std::numeric_limits<double>::quiet_NaN();
  if (source.empty() || target.size() == 0) return out;
  const detail::CentredKdTree& tree = IcpAccess::Of(target).tree;
  const std::size_t stride = Stride(source.size(), max_points);
  const Eigen::Matrix3d rot = transform.topLeftCorner<3, 3>();
  const Eigen::Vector3d trans = transform.topRightCorner<3, 1>() - tree.origin();
  const Nearest nn = NearestOfStrided(source, stride, tree, rot, trans);
  std::size_t near = 0;
  const std::size_t total = nn.found.size();
  double sum = 0;
  for (std::size_t k = 0; k < total; ++k) {
    if (nn.found[k] && nn.squared[k] <= distance * distance) {
      ++near;
      sum += nn.squared[k];
    }
  }
  out.share = static_cast<double>(near) / static_cast<double>(total);
  if (near > 0) out.rmse_m = std::sqrt(sum / static_cast<double>(near));
  return out;
}

PoseConstraint ConstrainPose(const cloud::PointCloud& source, const IcpTarget& target,
                             const Eigen::Matrix4d& transform, double distance,
                             std::size_t max_points) {
  PoseConstraint out;
  if (source.empty() || target.size() < 3) return out;
  const detail::CentredKdTree& tree = IcpAccess::Of(target).tree;
  LazyNormals& normals = IcpAccess::Of(target).normals;
  const std::size_t stride = Stride(source.size(), max_points);
  const Eigen::Matrix3d rot = transform.topLeftCorner<3, 3>();
  const Eigen::Vector3d trans = transform.topRightCorner<3, 1>() - tree.origin();
  std::vector<Eigen::Vector3d> at, n;
  double plane = 0;
  const Nearest nn = NearestOfStrided(source, stride, tree, rot, trans);
  std::vector<std::size_t> wanted;
  for (std::size_t k = 0; k < nn.found.size(); ++k)
    if (nn.found[k] && nn.squared[k] <= distance * distance) wanted.push_back(nn.index[k]);
  normals.Ensure(&wanted);
  for (std::size_t k = 0; k < nn.found.size(); ++k) {
    if (!nn.found[k] || nn.squared[k] > distance * distance) continue;
    const Eigen::Vector3d q = rot * source.xyz[k * stride] + trans;
    const std::size_t index = nn.index[k];
    const Eigen::Vector3d& normal = normals.At(index);
    if (normal.squaredNorm() < 0.5) continue;  // no plane there (too few or collinear points)
    const double r = normal.dot(q - tree.Centred(index));
    plane += r * r;
    at.push_back(q);
    n.push_back(normal);
  }
  out.pairs = at.size();
  if (at.size() < 6) return out;
  out.plane_rmse_m = std::sqrt(plane / static_cast<double>(at.size()));
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& q : at) c += q;
  c /= static_cast<double>(at.size());
  double radius = 0;
  for (const auto& q : at) radius += (q - c).squaredNorm();
  radius = std::sqrt(radius / static_cast<double>(at.size()));
  Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
  for (std::size_t k = 0; k < at.size(); ++k) {
    Eigen::Matrix<double, 6, 1> j;
    j.head<3>() = (at[k] - c).cross(n[k]) / std::max(radius, 1e-9);
    j.tail<3>() = n[k];
    h += j * j.transpose();
  }
  h /= static_cast<double>(at.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(h);
  out.eigenvalues = es.eigenvalues().cwiseMax(0.0);
  out.weakest = es.eigenvectors().col(0);
  return out;
}

IcpResult RefineIcp(const cloud::PointCloud& source, const cloud::PointCloud& target,
                    const Eigen::Matrix4d& initial, const IcpSettings& s) {
  if (source.empty() || target.size() < 3) {
    IcpResult r;
    r.transform = initial;
    return r;
  }
  return RefineIcp(source, IcpTarget(target), initial, s);
}

IcpResult RefineIcp(const cloud::PointCloud& source, const IcpTarget& prepared,
                    const Eigen::Matrix4d& initial, const IcpSettings& s) {
  IcpResult r;
  r.transform = initial;
  if (source.empty() || prepared.size() < 3) return r;
  const detail::CentredKdTree& tree = IcpAccess::Of(prepared).tree;
  LazyNormals& normals = IcpAccess::Of(prepared).normals;
  const Eigen::Vector3d origin = tree.origin();
  const std::size_t stride = Stride(source.size(), s.max_points);
  std::vector<Eigen::Vector3d> src;  // centred source sample, before the current transform
  for (std::size_t i = 0; i < source.size(); i += stride) src.push_back(source.xyz[i] - origin);
  // The transform in the centred frame: x_c' = R x_c + t with x_c = x - origin.
  Eigen::Matrix3d rot = initial.topLeftCorner<3, 3>();
  Eigen::Vector3d trans = rot * origin + initial.topRightCorner<3, 1>() - origin;
  std::vector<std::pair<double, std::size_t>> pairs;
  std::vector<std::size_t> match(src.size()), near_index(src.size()), wanted;
  std::vector<float> near_squared(src.size());
  std::vector<uint8_t> near(src.size());
  std::vector<Eigen::Vector3d> plane_src, plane_n;
  Eigen::Vector3d low = src.front(), high = src.front();
  for (const Eigen::Vector3d& p : src) low = low.cwiseMin(p), high = high.cwiseMax(p);
  const int patience =
      s.block_patience > 0 && (high - low).norm() > kBlockExtentM ? s.block_patience : s.patience;
  for (double gate : s.max_distance_m) {
    const bool scaled = s.estimate_scale && gate <= s.scale_gate_m;
    double best_rms = std::numeric_limits<double>::infinity();
    int stalled = 0;
    r.converged = false;
    for (int it = 0; it < s.iterations_per_stage; ++it) {
      if (s.cancel && s.cancel->load()) break;
      // The nearest target points of the sample on every core (on a survey block these
      // queries and the planes' normals are ICP's cost); pairs are gathered below in index
      // order, so the result does not depend on the threads.
      const unsigned threads = src.size() >= 2000 ? cloud::DefaultThreads() : 1;
      cloud::ParallelFor(threads, threads, [&](std::size_t part) {
        for (std::size_t i = src.size() * part / threads; i < src.size() * (part + 1) / threads;
             ++i) {
          near[i] = tree.NearestCentred(rot * src[i] + trans, &near_index[i], &near_squared[i]) &&
                    std::sqrt(static_cast<double>(near_squared[i])) <= gate;
        }
      });
      if (s.metric == IcpMetric::kPlane) {
        wanted.clear();
        for (std::size_t i = 0; i < src.size(); ++i)
          if (near[i]) wanted.push_back(near_index[i]);
        normals.Ensure(&wanted);
      }
      // Pairs keyed by what is minimised: the distance to the matched point or to its plane.
      pairs.clear();
      for (std::size_t i = 0; i < src.size(); ++i) {
        if (!near[i]) continue;
        const std::size_t index = near_index[i];
        const Eigen::Vector3d q = rot * src[i] + trans;
        double d = std::sqrt(static_cast<double>(near_squared[i]));
        if (s.metric == IcpMetric::kPlane) {
          const Eigen::Vector3d& n = normals.At(index);
          if (n.squaredNorm() == 0) continue;
          d = std::fabs(n.dot(q - tree.Centred(index)));
        }
        match[i] = index;
        pairs.emplace_back(d, i);
      }
      if (pairs.size() < 6) break;
      // Trimmed: the closest share of the pairs only, so non-overlapping parts (and, for
      // planes, canopy whose local "planes" are noise) do not pull.
      const auto keep = std::max<std::size_t>(6, static_cast<std::size_t>(s.trim * pairs.size()));
      std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(keep - 1),
                       pairs.end());
      pairs.resize(keep);
      Eigen::Matrix3Xd a(3, keep), b(3, keep);
      double sum_sq = 0;
      for (std::size_t k = 0; k < keep; ++k) {
        a.col(static_cast<Eigen::Index>(k)) = src[pairs[k].second];
        b.col(static_cast<Eigen::Index>(k)) = tree.Centred(match[pairs[k].second]);
        sum_sq += pairs[k].first * pairs[k].first;
      }
      Eigen::Matrix3d new_rot = rot;
      Eigen::Vector3d new_trans = trans;
      if (s.metric == IcpMetric::kPlane) {
        plane_src.resize(keep);
        plane_n.resize(keep);
        for (std::size_t k = 0; k < keep; ++k) {
          const std::size_t i = pairs[k].second;
          plane_src[k] = rot * src[i] + trans;
          plane_n[k] = normals.At(match[i]);
        }
        PlaneStep(plane_src, b, plane_n, &new_rot, &new_trans);
      } else {
        // The best rotation does not depend on the scale; the pose's scale is kept and only
        // ScaleStep changes it (bounded per iteration, as for planes).
        const Eigen::Matrix4d u = Eigen::umeyama(a, b, false);
        new_rot = u.topLeftCorner<3, 3>() * std::cbrt(rot.determinant());
        new_trans = b.rowwise().mean() - new_rot * a.rowwise().mean();
      }
      if (scaled) ScaleStep(a, b, s.max_scale_step, &new_rot, &new_trans);
      // Largest displacement of the sample caused by this update.
      double moved = 0;
      for (const Eigen::Vector3d& p :
           {Eigen::Vector3d(a.rowwise().minCoeff()), Eigen::Vector3d(a.rowwise().maxCoeff())}) {
        moved = std::max(moved, ((new_rot * p + new_trans) - (rot * p + trans)).norm());
      }
      rot = new_rot;
      trans = new_trans;
      ++r.iterations;
      r.rmse_m = std::sqrt(sum_sq / keep);
      r.pairs = keep;
      if (moved < s.min_update_m) {
        r.converged = true;
        break;
      }
      // Noisy data can leave the pose wandering in a flat basin: stop once the trimmed
      // residual has not improved for a few iterations.
      if (r.rmse_m < best_rms * (1 - s.min_gain)) {
        best_rms = r.rmse_m;
        stalled = 0;
      } else if (patience > 0 && ++stalled >= patience) {
        r.converged = true;
        break;
      }
    }
  }
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = rot;
  t.topRightCorner<3, 1>() = trans + origin - rot * origin;
  r.transform = t;
  return r;
}

}  // namespace lprnet::solve
