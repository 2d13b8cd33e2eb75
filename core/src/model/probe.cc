#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "lprnet/model/blocks.h"
#include "lprnet/model/train.h"

namespace lprnet::model {

ProbeResult Probe(const Model& model, const cloud::PointCloud& c, uint64_t seed,
                  double min_coverage, double robust_scale) {
  const ModelConfig& config = model.config();
  const patch::GroupSettings g = model.Grouping();
  const bool soft = g.grouping == patch::Grouping::kSoft;
  // Soft pools take what a block has (as IC-LK does on a tile); others need a full input.
  const std::size_t least =
      soft ? 2 * std::max(g.groups, g.group_size) : static_cast<std::size_t>(config.input_points);
  const patch::Points block = CentralBlock(c, config.block_size_m, config.scale_m, least);
  const ViewSettings views;
  const patch::Points a_points = MakeView(block, config.scale_m, views, seed * 2 + 1);
  const patch::Points b_points = MakeView(block, config.scale_m, views, seed * 2 + 2);
  // Soft models are probed at their finest level, where the pose is placed.
  std::vector<patch::SoftLevel> a_levels, b_levels;
  if (soft) {
    a_levels = patch::SoftLevels(a_points, g.input_points, g.levels, g.soft_radius);
    b_levels = patch::SoftLevels(b_points, g.input_points, g.levels, g.soft_radius, &a_levels);
  }
  const patch::PatchSet a =
      soft ? patch::SoftGroup(a_levels.back().pool, patch::FpsCentres(a_points, g.groups),
                              g.group_size, a_levels.back().radius)
           : patch::Group(a_points, g);
  const bool anchored = config.centres == "anchored";
  // Own-centre models move the second view's patches; anchored ones regroup it per motion.
  const patch::PatchSet bb = anchored ? patch::PatchSet{} : patch::Group(b_points, g);
  // Soft models are compared as IC-LK compares them near the truth: on the tokens the moving
  // view covers at the true pose only (held for every offset, as the solve holds its mask within
  // an iteration), also out of attention for models trained so.
  std::vector<uint8_t> ignored, attention;
  if (soft && anchored && min_coverage > 0) {
    const std::vector<double> ca = patch::TokenWeights(a);
    const std::vector<double> cb = patch::TokenWeights(
        patch::SoftGroup(b_levels.back().pool, a.centres, g.group_size, a_levels.back().radius));
    ignored = patch::Uncovered(cb, ca, min_coverage);
    if (config.mask_uncovered) attention = ignored;
  }
  Eigen::VectorXf fa = model.CompareFeatures({a}, attention)[0];
  Eigen::VectorXf keep = Eigen::VectorXf::Ones(fa.size());
  if (!ignored.empty()) {
    const auto width = fa.size() / static_cast<Eigen::Index>(ignored.size());
    for (std::size_t t = 0; t < ignored.size(); ++t) {
      if (ignored[t]) keep.segment(static_cast<Eigen::Index>(t) * width, width).setZero();
    }
  }
  fa = fa.cwiseProduct(keep);
  const double norm = std::max(1e-12, static_cast<double>(fa.norm()));
  // Robust weights need the dense residual's tokens: soft anchored models have them.
  const bool robust = robust_scale > 0 && soft && anchored;
  const std::vector<uint8_t> uncovered = !robust           ? std::vector<uint8_t>()
                                         : ignored.empty() ? std::vector<uint8_t>(a.groups, 0)
                                                           : ignored;

  ProbeResult r;
  r.robust_scale = robust ? robust_scale : 0;
  auto sweep = [&](auto make, const std::vector<double>& offsets, std::vector<double>* out) {
    std::vector<Eigen::Matrix4f> motions;
    for (double v : offsets) motions.push_back(make(v));
    std::vector<Eigen::VectorXf> features;
    if (anchored) {
      // The moved view regrouped around the reference's centres, as IC-LK compares them.
      std::vector<patch::PatchSet> sets;
      for (const auto& m : motions) {
        sets.push_back(soft ? patch::SoftGroup(patch::Transformed(b_levels.back().pool, m),
                                               a.centres, g.group_size, a_levels.back().radius)
                            : patch::GroupAround(patch::Transformed(b_points, m), a.centres, g));
      }
      features = model.CompareFeatures(sets, attention);
    } else {
      features = model.FeaturesUnderMotions(bb, motions);
    }
    for (const auto& f : features) {
      if (!robust) {
        out->push_back((f.cwiseProduct(keep) - fa).norm() / norm);
        continue;
      }
      // The cost IC-LK lowers at this pose: Huber weights about the median covered token.
      const auto width = f.size() / static_cast<Eigen::Index>(uncovered.size());
      std::vector<double> res(uncovered.size());
      for (std::size_t t = 0; t < res.size(); ++t) {
        const auto at = static_cast<Eigen::Index>(t) * width;
        res[t] = (f.segment(at, width) - fa.segment(at, width)).norm();
      }
      const std::vector<double> w = patch::RobustTokenWeights(res, uncovered, robust_scale);
      double sum = 0;
      for (std::size_t t = 0; t < res.size(); ++t) sum += w[t] * res[t] * res[t];
      out->push_back(std::sqrt(sum) / norm);
    }
  };
  for (int d = -30; d <= 30; d += 5) {
    r.yaw_deg.push_back(d);
    r.tilt_deg.push_back(d);
  }
  for (int k = -8; k <= 8; ++k) r.shift_m.push_back(0.25 * k);
  auto rotation = [](const Eigen::Vector3f& axis) {
    return [axis](double deg) {
      Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
      m.topLeftCorner<3, 3>() = AxisAngle(axis, static_cast<float>(deg * M_PI / 180));
      return m;
    };
  };
  sweep(rotation(Eigen::Vector3f::UnitZ()), r.yaw_deg, &r.mismatch);
  sweep(rotation(Eigen::Vector3f::UnitX()), r.tilt_deg, &r.tilt_mismatch);
  sweep(
      [&](double m) {
        Eigen::Matrix4f t = Eigen::Matrix4f::Identity();
        t(0, 3) = static_cast<float>(m / config.scale_m);
        return t;
      },
      r.shift_m, &r.shift_mismatch);
  return r;
}

}  // namespace lprnet::model
