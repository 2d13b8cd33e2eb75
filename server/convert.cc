#include "convert.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "lprnet/pipeline/report.h"

namespace lprnet::server {

namespace {

template <class Proto, class Core>
Core FromEnum(Proto value, const std::vector<std::pair<Proto, Core>>& table, Core unset,
              Proto unspecified, const char* what) {
  if (value == unspecified) return unset;
  for (const auto& [p, c] : table)
    if (p == value) return c;
  throw std::invalid_argument(std::string("unknown ") + what + " " +
                              std::to_string(static_cast<int>(value)));
}

const std::vector<std::pair<v1::Method, pipeline::Method>>& Methods() {
  using pipeline::Method;
  static const std::vector<std::pair<v1::Method, Method>> table = {
      {v1::METHOD_LPRNET, Method::kLprnet},
      {v1::METHOD_FMR, Method::kFmr},
      {v1::METHOD_POINTNETLK, Method::kPointNetLk},
      {v1::METHOD_ICP, Method::kIcp},
      {v1::METHOD_ICP_PLANE, Method::kIcpPlane},
      {v1::METHOD_GICP, Method::kGicp},
      {v1::METHOD_NDT, Method::kNdt},
      {v1::METHOD_FPFH_RANSAC, Method::kFpfhRansac},
      {v1::METHOD_ROBUST_ICP, Method::kRobustIcp}};
  return table;
}

}  // namespace

pipeline::RegisterSettings ToCore(const v1::RegisterSettings& p) {
  pipeline::RegisterSettings s;
  if (p.has_refine()) s.refine = p.refine();
  if (p.has_learned()) s.learned = p.learned();
  if (p.has_refine_with_ground()) s.refine_with_ground = p.refine_with_ground();
  if (p.has_learned_with_ground()) s.learned_with_ground = p.learned_with_ground();
  s.method =
      FromEnum(p.method(), Methods(), pipeline::Method::kLprnet, v1::METHOD_UNSPECIFIED, "method");
  s.coarse = FromEnum<v1::CoarseMode, pipeline::CoarseMode>(
      p.coarse(),
      {{v1::COARSE_AUTO, pipeline::CoarseMode::kAuto},
       {v1::COARSE_OFF, pipeline::CoarseMode::kOff},
       {v1::COARSE_FALLBACK, pipeline::CoarseMode::kFallback}},
      pipeline::CoarseMode::kAuto, v1::COARSE_MODE_UNSPECIFIED, "coarse mode");
  s.icp.metric = FromEnum<v1::IcpMetric, solve::IcpMetric>(
      p.icp_metric(),
      {{v1::ICP_METRIC_PLANE, solve::IcpMetric::kPlane},
       {v1::ICP_METRIC_POINT, solve::IcpMetric::kPoint}},
      solve::IcpMetric::kPlane, v1::ICP_METRIC_UNSPECIFIED, "icp_metric");
  s.surface_match = FromEnum<v1::SurfaceMatch, pipeline::SurfaceMatch>(
      p.surface_match(),
      {{v1::SURFACE_MATCH_AUTO, pipeline::SurfaceMatch::kAuto},
       {v1::SURFACE_MATCH_ON, pipeline::SurfaceMatch::kOn},
       {v1::SURFACE_MATCH_OFF, pipeline::SurfaceMatch::kOff}},
      pipeline::SurfaceMatch::kAuto, v1::SURFACE_MATCH_UNSPECIFIED, "surface_match");
  s.transform = FromEnum<v1::TransformKind, pipeline::TransformKind>(
      p.transform(),
      {{v1::TRANSFORM_KIND_RIGID, pipeline::TransformKind::kRigid},
       {v1::TRANSFORM_KIND_SIMILARITY, pipeline::TransformKind::kSimilarity}},
      pipeline::TransformKind::kRigid, v1::TRANSFORM_KIND_UNSPECIFIED, "transform");
  if (p.has_remove_ground()) s.remove_ground = p.remove_ground();
  if (p.tile_size_m() != 0 && !(p.tile_size_m() >= 10 && p.tile_size_m() <= 1000))
    throw std::invalid_argument("tile_size_m must be 0 (60 m) or 10..1000 m");
  if (p.tile_size_m() > 0) s.tile_size_m = p.tile_size_m();
  if (p.target_surface_m() != 0 && !(p.target_surface_m() >= 0.1 && p.target_surface_m() <= 10))
    throw std::invalid_argument("target_surface_m must be 0 (off) or 0.1..10 m");
  s.target_surface_m = p.target_surface_m();
  if (p.has_learned_target_surface_m()) {
    const double m = p.learned_target_surface_m();
    if (m != 0 && !(m >= 0.1 && m <= 10))
      throw std::invalid_argument("learned_target_surface_m must be 0 (off) or 0.1..10 m");
    s.learned_target_surface_m = m;
  }
  if (p.icp_gates_m_size() > 12) throw std::invalid_argument("icp_gates_m holds at most 12 gates");
  for (int i = 0; i < p.icp_gates_m_size(); ++i) {
    const double g = p.icp_gates_m(i);
    if (!(g >= 0.01 && g <= 100))
      throw std::invalid_argument("icp_gates_m: each gate must be 0.01..100 m");
    if (i > 0 && g > p.icp_gates_m(i - 1))
      throw std::invalid_argument(
          "icp_gates_m: gates run coarse to fine (none larger than the "
          "one before)");
  }
  if (p.icp_gates_m_size() > 0)
    s.icp.max_distance_m.assign(p.icp_gates_m().begin(), p.icp_gates_m().end());
  s.unify.force = p.force_crs();
  s.unify.source_crs = p.source_crs();
  s.unify.target_crs = p.target_crs();
  return s;
}

void MatrixToProto(const Eigen::Matrix4d& m, google::protobuf::RepeatedField<double>* out) {
  out->Clear();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out->Add(m(r, c));
}

std::optional<Eigen::Matrix4d> MatrixFromProto(const google::protobuf::RepeatedField<double>& m,
                                               const char* what) {
  if (m.empty()) return std::nullopt;
  if (m.size() != 16) {
    throw std::invalid_argument(std::string(what) + " needs 16 values (row-major 4x4), got " +
                                std::to_string(m.size()));
  }
  Eigen::Matrix4d out;
  for (int i = 0; i < 16; ++i) {
    if (!std::isfinite(m[i])) throw std::invalid_argument(std::string(what) + " is not finite");
    out(i / 4, i % 4) = m[i];
  }
  return out;
}

v1::Verdict VerdictToProto(pipeline::Verdict v) {
  switch (v) {
    case pipeline::Verdict::kGood:
      return v1::VERDICT_GOOD;
    case pipeline::Verdict::kUncertain:
      return v1::VERDICT_UNCERTAIN;
    case pipeline::Verdict::kFailed:
      return v1::VERDICT_FAILED;
  }
  return v1::VERDICT_UNSPECIFIED;
}

pipeline::Verdict VerdictFromProto(v1::Verdict v) {
  switch (v) {
    case v1::VERDICT_UNSPECIFIED:
    case v1::VERDICT_GOOD:
      return pipeline::Verdict::kGood;
    case v1::VERDICT_UNCERTAIN:
      return pipeline::Verdict::kUncertain;
    case v1::VERDICT_FAILED:
      return pipeline::Verdict::kFailed;
    default:
      throw std::invalid_argument("accept must be a Verdict, not " + std::to_string(v));
  }
}

void ToProto(const pipeline::Quality& q, v1::Quality* out) {
  out->set_verdict(VerdictToProto(q.verdict));
  for (const auto& why : q.reasons) out->add_reasons(why);
  out->set_solved(q.solved);
  if (!q.solved) return;
  out->set_inlier_distance_m(q.inlier_distance_m);
  out->set_overlap(q.overlap);
  out->set_inliers_before(q.inliers_before);
  out->set_inliers_after(q.inliers_after);
  out->set_inlier_rmse_m(q.inlier_rmse_m);
  out->set_constraint(q.constraint);
  for (double e : q.eigenvalues) out->add_eigenvalues(e);
  out->set_weakest(q.weakest);
  out->set_peak(q.peak);
  if (std::isfinite(q.coarse_margin)) out->set_coarse_margin(q.coarse_margin);
}

void ToProto(const pipeline::RegisterResult& r, v1::RegisterResponse* out) {
  ToProto(r.quality, out->mutable_quality());
  out->set_method(v1::METHOD_UNSPECIFIED);
  for (const auto& [wire, core] : Methods())
    if (core == r.method) out->set_method(wire);
  out->set_reprojected(r.reprojected);
  out->set_ms(r.ms);
  out->set_report_json(pipeline::RegisterJson(r).dump());
  if (!r.quality.solved) return;  // nothing was measured: no transform, no figures
  MatrixToProto(r.transform, out->mutable_transform());
  MatrixToProto(r.transform_unrefined, out->mutable_transform_unrefined());
  MatrixToProto(r.transform_learned, out->mutable_transform_learned());
  out->set_converged(r.converged);
  out->set_iterations(r.iterations);
  out->set_rmse(r.rmse);
  out->set_rmse_initial(r.rmse_initial);
  out->set_rmse_unrefined(r.rmse_unrefined);
  out->set_learned_accepted(r.learned_accepted);
  out->set_coarse_searched(r.coarse_searched);
  out->set_ground_source(r.ground_source);
  out->set_ground_target(r.ground_target);
  out->set_ground_kept(r.ground_kept);
  out->set_surface_matched(r.surface_matched);
  out->set_scale(r.scale);
  MatrixToProto(r.transform_coarse, out->mutable_transform_coarse());
  out->set_inliers(r.inliers);
  out->set_inliers_initial(r.inliers_initial);
  out->set_coarse_applied(r.coarse_applied);
  out->set_coarse_score(r.coarse_score);
  out->set_coarse_share(r.coarse_share);
  out->set_coarse_converged(r.coarse_converged);
  for (const auto& t : r.tiles) {
    v1::TileResult* p = out->add_tiles();
    for (double v : {t.rect.xmin, t.rect.ymin, t.rect.xmax, t.rect.ymax}) p->add_rect(v);
    p->set_source_points(t.source_points);
    p->set_target_points(t.target_points);
    p->set_iterations(t.iterations);
    p->set_converged(t.converged);
    p->set_mismatch_initial(t.mismatch_initial);
    p->set_mismatch_final(t.mismatch_final);
    p->set_inlier(t.inlier);
    MatrixToProto(t.transform, p->mutable_transform());
  }
  for (const auto& [stage, ms] : r.stage_ms) (*out->mutable_stage_ms())[stage] = ms;
}

void ToProto(const pipeline::PairMetrics& m, v1::EvaluateResponse* out) {
  out->set_nn_rmse_before(m.before.nn_rmse);
  out->set_dsm_diff_before(m.before.dsm_diff);
  if (m.after) {
    out->set_nn_rmse_after(m.after->nn_rmse);
    out->set_dsm_diff_after(m.after->dsm_diff);
  }
  if (m.gt) {
    out->set_has_ground_truth(true);
    out->set_rre_deg(m.gt->rre_deg);
    out->set_rte_m(m.gt->rte_m);
    out->set_rmse_t(m.gt->rmse_t);
  }
  out->set_report_json(pipeline::MetricsJson(m).dump());
}

void ToProto(const pipeline::BenchResult& b, v1::EvaluateResponse* out) {
  for (const auto& row : b.methods) {
    v1::BenchmarkRow* p = out->add_rows();
    p->set_method(row.method);
    p->set_pairs(static_cast<uint32_t>(row.pairs));
    p->set_strict(row.strict);
    p->set_loose(row.loose);
    p->set_median_rre_deg(row.median_rre_deg);
    p->set_median_rte_m(row.median_rte_m);
    p->set_rmse_t(row.rmse_t);
    p->set_median_ms(row.median_ms);
  }
  out->set_report_json(nlohmann::json{{"benchmark", pipeline::BenchJson(b)["methods"]}}.dump());
}

}  // namespace lprnet::server
