// The PCL baselines and Fast and Robust ICP; part of the lprnet-pcl module (common/modules.h).
#include "lprnet/solve/baselines.h"

#include <pcl/features/fpfh.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/registration/gicp.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/ndt.h>
#include <pcl/registration/sample_consensus_prerejective.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>

#include "../common/pcl_cloud.h"
#include "../modules/pcl_impl.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::solve {
namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using CloudN = pcl::PointCloud<pcl::PointNormal>;

// float32 PCL clouds about a common origin (the target's centroid), voxel-downsampled.
Cloud::Ptr ToPcl(const cloud::PointCloud& c, const Eigen::Vector3d& origin, double voxel) {
  const Cloud::Ptr raw = detail::ToPcl(c, origin);
  if (voxel <= 0) return raw;
  auto out = pcl::make_shared<Cloud>();
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(raw);
  grid.setLeafSize(static_cast<float>(voxel), static_cast<float>(voxel), static_cast<float>(voxel));
  grid.filter(*out);
  return out;
}

pcl::PointCloud<pcl::Normal>::Ptr Normals(const Cloud::Ptr& c, double radius) {
  auto normals = pcl::make_shared<pcl::PointCloud<pcl::Normal>>();
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(c);
  ne.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  ne.setRadiusSearch(radius);
  ne.setViewPoint(0, 0, 1e4);  // aerial: normals face the sky
  ne.compute(*normals);
  return normals;
}

CloudN::Ptr WithNormals(const Cloud::Ptr& c, double radius) {
  const auto n = Normals(c, radius);
  auto out = pcl::make_shared<CloudN>();
  for (std::size_t i = 0; i < c->size(); ++i) {
    if (!std::isfinite((*n)[i].normal_x)) continue;
    pcl::PointNormal p;
    p.x = (*c)[i].x;
    p.y = (*c)[i].y;
    p.z = (*c)[i].z;
    p.normal_x = (*n)[i].normal_x;
    p.normal_y = (*n)[i].normal_y;
    p.normal_z = (*n)[i].normal_z;
    out->push_back(p);
  }
  return out;
}

// Fast and Robust ICP (Zhang, Yao, Deng 2022): point-to-point with the Welsch function, whose
// scale nu shrinks from 3x the median residual towards a floor, and Anderson acceleration on
// the 6-vector of the transform's parameterisation (here: the twist of the increment
// relative to the start, via SVD-solved weighted Procrustes). Written from the paper.
BaselineResult RobustIcp(const Cloud::Ptr& src, const Cloud::Ptr& dst, const Eigen::Matrix4d& init,
                         const BaselineSettings& s) {
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(dst);
  std::vector<Eigen::Vector3d> p(src->size());
  for (std::size_t i = 0; i < src->size(); ++i) p[i] = (*src)[i].getVector3fMap().cast<double>();
  Eigen::Matrix4d T = init;
  pcl::Indices idx(1);
  std::vector<float> sq(1);
  std::vector<Eigen::Vector3d> q(p.size());
  std::vector<double> r(p.size());
  // Correspondences and residuals for a transform.
  auto match = [&](const Eigen::Matrix4d& t) {
    double energy = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Eigen::Vector3d m = t.topLeftCorner<3, 3>() * p[i] + t.topRightCorner<3, 1>();
      tree.nearestKSearch(pcl::PointXYZ(float(m.x()), float(m.y()), float(m.z())), 1, idx, sq);
      q[i] = (*dst)[idx[0]].getVector3fMap().cast<double>();
      r[i] = std::sqrt(sq[0]);
      energy += r[i];
    }
    return energy;
  };
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  match(T);
  double nu = std::max(3.0 * median(r), 0.3);
  const double nu_min = 0.05;
  BaselineResult out;
  // Anderson acceleration over the fixed-point map G(x) = Procrustes(x) in the 12-vector of
  // [R | t] (projected back onto SO(3) with SVD), memory m = 5.
  const int memory = 5;
  std::vector<Eigen::VectorXd> gs, fs;
  auto flat = [](const Eigen::Matrix4d& t) {
    Eigen::VectorXd v(12);
    for (int i = 0; i < 12; ++i) v[i] = t(i / 4, i % 4);
    return v;
  };
  auto unflat = [](const Eigen::VectorXd& v) {
    Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
    for (int i = 0; i < 12; ++i) t(i / 4, i % 4) = v[i];
    t.topLeftCorner<3, 3>() = cloud::NearestRotation(t.topLeftCorner<3, 3>());
    return t;
  };
  auto welsch_energy = [&](double nu_now) {
    double e = 0;
    for (double ri : r) e += 1 - std::exp(-ri * ri / (2 * nu_now * nu_now));
    return e;
  };
  for (int it = 0; it < s.iterations; ++it) {
    // Weighted Procrustes with Welsch weights.
    double wsum = 0;
    Eigen::Vector3d mp = Eigen::Vector3d::Zero(), mq = Eigen::Vector3d::Zero();
    std::vector<double> w(p.size());
    for (std::size_t i = 0; i < p.size(); ++i) {
      w[i] = r[i] > s.max_distance_m ? 0 : std::exp(-r[i] * r[i] / (2 * nu * nu));
      wsum += w[i];
      mp += w[i] * p[i];
      mq += w[i] * q[i];
    }
    if (wsum < 1e-9) break;
    mp /= wsum;
    mq /= wsum;
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < p.size(); ++i) h += w[i] * (p[i] - mp) * (q[i] - mq).transpose();
    const Eigen::Matrix3d R = cloud::NearestRotation(h.transpose());  // maximises tr(R h)
    Eigen::Matrix4d g = Eigen::Matrix4d::Identity();
    g.topLeftCorner<3, 3>() = R;
    g.topRightCorner<3, 1>() = mq - R * mp;
    // Anderson step, kept only when it does not raise the energy (the paper's safeguard).
    const Eigen::VectorXd x = flat(T), gx = flat(g);
    gs.push_back(gx);
    fs.push_back(gx - x);
    if (static_cast<int>(gs.size()) > memory + 1) {
      gs.erase(gs.begin());
      fs.erase(fs.begin());
    }
    Eigen::Matrix4d next = g;
    if (gs.size() >= 2) {
      const int m = static_cast<int>(gs.size()) - 1;
      Eigen::MatrixXd dF(12, m), dG(12, m);
      for (int k = 0; k < m; ++k) {
        dF.col(k) = fs[k + 1] - fs[k];
        dG.col(k) = gs[k + 1] - gs[k];
      }
      const Eigen::VectorXd gamma = dF.colPivHouseholderQr().solve(fs.back());
      const Eigen::Matrix4d accelerated = unflat(gs.back() - dG * gamma);
      const double e_plain = (match(g), welsch_energy(nu));
      const std::vector<double> r_plain = r;
      const std::vector<Eigen::Vector3d> q_plain = q;
      if ((match(accelerated), welsch_energy(nu)) < e_plain) {
        next = accelerated;
      } else {
        r = r_plain;
        q = q_plain;
        gs.assign(1, gx);  // restart the history
        fs.assign(1, gx - x);
      }
    } else {
      match(g);
    }
    const double step = (flat(next) - x).norm();
    T = next;
    out.iterations = it + 1;
    if (step < 1e-6) {
      if (nu <= nu_min) {
        out.converged = true;
        break;
      }
      nu = std::max(nu / 2, nu_min);  // graduated non-convexity
      gs.clear();
      fs.clear();
    }
  }
  out.transform = T;
  return out;
}

}  // namespace

namespace {

// PCL keeps the count of iterations it ran in a protected member; this reads it.
template <class Registration>
struct Counted : Registration {
  int Iterations() const { return this->nr_iterations_; }
};

}  // namespace

BaselineResult RunBaselineFile(Baseline method, const cloud::PointCloud& source,
                               const cloud::PointCloud& target, const Eigen::Matrix4d& initial,
                               const BaselineSettings& s) {
  // Work about the target's centroid: initial' = Tr(-o) initial Tr(o).
  const Eigen::Vector3d o = cloud::Centroid(target);
  Eigen::Matrix4d shift = Eigen::Matrix4d::Identity(), back = Eigen::Matrix4d::Identity();
  shift.topRightCorner<3, 1>() = -o;
  back.topRightCorner<3, 1>() = o;
  const Eigen::Matrix4d init = shift * initial * back;
  const Cloud::Ptr src = ToPcl(source, o, s.voxel_m), dst = ToPcl(target, o, s.voxel_m);
  if (src->size() < 10 || dst->size() < 10)
    throw std::invalid_argument(std::string("too few points for ") + BaselineName(method));
  BaselineResult out;
  Eigen::Matrix4f guess = init.cast<float>();
  // One PCL registration from `guess` on the given clouds (NDT ignores the distance gate).
  auto run = [&](auto& reg, const auto& in, const auto& ref) {
    reg.setInputSource(in);
    reg.setInputTarget(ref);
    reg.setMaxCorrespondenceDistance(s.max_distance_m);
    reg.setMaximumIterations(s.iterations);
    typename std::decay_t<decltype(*in)> aligned;
    reg.align(aligned, guess);
    out.transform = reg.getFinalTransformation().template cast<double>();
    out.converged = reg.hasConverged();
    out.iterations = reg.Iterations();
  };
  // PCL's ICP defaults (transformation epsilon 0) stop only on an update that is exactly the
  // identity in float, so when it stopped depended on the machine (400 iterations on one, fewer
  // on another): 1e-8 stops it once an update moves under 0.1 mm and 0.1 mrad.
  constexpr double kIcpEpsilon = 1e-8;
  if (method == Baseline::kIcp) {
    Counted<pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ>> icp;
    icp.setTransformationEpsilon(kIcpEpsilon);
    run(icp, src, dst);
  } else if (method == Baseline::kIcpPlane) {
    Counted<pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal>> icp;
    icp.setTransformationEpsilon(kIcpEpsilon);
    run(icp, WithNormals(src, s.normal_radius_m), WithNormals(dst, s.normal_radius_m));
  } else if (method == Baseline::kGicp) {
    Counted<pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ>> gicp;
    run(gicp, src, dst);
  } else if (method == Baseline::kNdt) {
    Counted<pcl::NormalDistributionsTransform<pcl::PointXYZ, pcl::PointXYZ>> ndt;
    ndt.setResolution(static_cast<float>(s.ndt_resolution_m));
    ndt.setStepSize(0.5);
    ndt.setTransformationEpsilon(1e-4);
    run(ndt, src, dst);
  } else if (method == Baseline::kFpfhRansac) {
    // Global: FPFH correspondences, prerejective RANSAC; the initial pose is not used. Its
    // cost is iterations x points (no early exit in PCL), so it runs on a coarser grid.
    const double v = std::max(s.voxel_m, s.ransac_voxel_m);
    const CloudN::Ptr sn = WithNormals(ToPcl(source, o, v), s.normal_radius_m),
                      tn = WithNormals(ToPcl(target, o, v), s.normal_radius_m);
    auto features = [&](const CloudN::Ptr& c) {
      auto f = pcl::make_shared<pcl::PointCloud<pcl::FPFHSignature33>>();
      pcl::FPFHEstimation<pcl::PointNormal, pcl::PointNormal, pcl::FPFHSignature33> est;
      est.setInputCloud(c);
      est.setInputNormals(c);
      est.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointNormal>>());
      est.setRadiusSearch(s.feature_radius_m);
      est.compute(*f);
      return f;
    };
    const auto fs = features(sn), ft = features(tn);
    pcl::SampleConsensusPrerejective<pcl::PointNormal, pcl::PointNormal, pcl::FPFHSignature33> sac;
    sac.setInputSource(sn);
    sac.setSourceFeatures(fs);
    sac.setInputTarget(tn);
    sac.setTargetFeatures(ft);
    sac.setMaximumIterations(s.ransac_iterations);
    sac.setNumberOfSamples(3);
    sac.setCorrespondenceRandomness(3);
    sac.setSimilarityThreshold(0.9f);
    sac.setMaxCorrespondenceDistance(static_cast<float>(1.5 * v));
    sac.setInlierFraction(0.25f);
    CloudN aligned;
    sac.align(aligned);
    out.converged = sac.hasConverged();
    out.transform = out.converged ? sac.getFinalTransformation().cast<double>() : init;
    out.iterations = s.ransac_iterations;  // PCL's prerejective loop has no early exit
  } else {
    out = RobustIcp(src, dst, init, s);
  }
  // PCL estimates in float32: make the rotation exactly orthonormal again.
  out.transform.topLeftCorner<3, 3>() = cloud::NearestRotation(out.transform.topLeftCorner<3, 3>());
  out.transform.row(3) << 0, 0, 0, 1;
  out.transform = back * out.transform * shift;
  return out;
}

}  // namespace lprnet::solve

namespace lprnet::detail {

solve::BaselineResult RunBaselineWithPcl(solve::Baseline method, const cloud::PointCloud& source,
                                         const cloud::PointCloud& target,
                                         const Eigen::Matrix4d& initial,
                                         const solve::BaselineSettings& settings) {
  return solve::RunBaselineFile(method, source, target, initial, settings);
}

}  // namespace lprnet::detail
