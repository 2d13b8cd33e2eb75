#include "lprnet/pipeline/report.h"

#include <cmath>
#include <vector>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"

namespace lprnet::pipeline {

using nlohmann::json;

json MatrixJson(const Eigen::Matrix4d& m) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  return rows;
}

namespace {

json TileJson(const TileResult& t) {
  return {{"rect", {t.rect.xmin, t.rect.ymin, t.rect.xmax, t.rect.ymax}},
          {"source_points", t.source_points},
          {"target_points", t.target_points},
          {"iterations", t.iterations},
          {"converged", t.converged},
          {"mismatch_initial", t.mismatch_initial},
          {"mismatch_final", t.mismatch_final},
          {"inlier", t.inlier},
          {"transform", MatrixJson(t.transform)}};
}

// JSON has no NaN: undefined values (no common DSM cell) become null.
json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json PairMetrics(cloud::PointCloud source, cloud::PointCloud target, const MetricsSettings& o,
                 eval::DsmGrid* diff) {
  preprocess::UnifyCrs(source, target, o.unify);
  const eval::NnStats all = eval::NearestNeighbourRmse(source, target);
  const eval::NnStats capped = eval::NearestNeighbourRmse(source, target, o.cap);
  std::size_t cells = 0;
  const double dsm = eval::DsmDifference(source, target, o.cell, diff, &cells);
  return {{"nn_rmse", all.rmse},      {"nn_rmse_capped", capped.rmse},
          {"cap_m", o.cap},           {"inlier_fraction", capped.inlier_fraction},
          {"dsm_diff", Number(dsm)},  {"dsm_cell_m", o.cell},
          {"dsm_common_cells", cells}};
}

}  // namespace

json ComputeMetrics(const cloud::PointCloud& source, const cloud::PointCloud& target,
                    const MetricsSettings& o) {
  json j;
  std::vector<eval::DsmGrid> panels(1);
  j["before"] = PairMetrics(source, target, o, &panels[0]);
  if (o.transform) {
    cloud::PointCloud moved = source;
    cloud::TransformInPlace(moved, *o.transform);
    moved.crs = target.crs;  // the transform maps into the target's coordinates
    panels.emplace_back();
    j["after"] = PairMetrics(moved, target, o, &panels[1]);
    j["transform"] = MatrixJson(*o.transform);
  }
  if (o.gt) {
    const Eigen::Matrix4d est = o.transform.value_or(Eigen::Matrix4d::Identity());
    const Eigen::Vector3d pivot = cloud::Centroid(source);
    const double unit = target.crs.linear_unit_m > 0 ? target.crs.linear_unit_m : 1.0;
    const double rre = eval::RotationErrorDeg(est, *o.gt);
    const double rte = eval::TranslationErrorM(est, *o.gt, pivot) * unit;
    j["gt"] = {{"rre_deg", rre},
               {"rte_m", rte},
               {"rmse_t", eval::RmseT({est}, {*o.gt}, {pivot})},
               {"strict", eval::Success(rre, rte, true)},
               {"loose", eval::Success(rre, rte, false)}};
  }
  if (!o.dsm_png.empty()) {
    eval::WriteDsmDifferencePng(o.dsm_png, panels);
    j["dsm_png"] = o.dsm_png;
  }
  return j;
}

json RegisterJson(const pipeline::RegisterResult& r) {
  json tiles = json::array();
  for (const auto& t : r.tiles) tiles.push_back(TileJson(t));
  json stages = json::object();
  for (const auto& [name, ms] : r.stage_ms) stages[name] = ms;
  return {{"transform", MatrixJson(r.transform)},
          {"transform_unrefined", MatrixJson(r.transform_unrefined)},
          {"transform_learned", MatrixJson(r.transform_learned)},
          {"converged", r.converged},
          {"iterations", r.iterations},
          {"rmse", r.rmse},
          {"rmse_initial", r.rmse_initial},
          {"rmse_unrefined", r.rmse_unrefined},
          {"reprojected", r.reprojected},
          {"method", r.method},
          {"coarse_applied", r.coarse_applied},
          {"coarse_score", r.coarse_score},
          {"height_shift_m", r.height_shift_m},
          {"transform_coarse", MatrixJson(r.transform_coarse)},
          {"learned_accepted", r.learned_accepted},
          {"ground_source", r.ground_source},
          {"ground_target", r.ground_target},
          {"ground_kept", r.ground_kept},
          {"tiles", tiles},
          {"stage_ms", stages},
          {"ms", r.ms}};
}

}  // namespace lprnet::pipeline
