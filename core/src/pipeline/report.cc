#include "lprnet/pipeline/report.h"

#include <cmath>
#include <cstdio>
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

json Vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

}  // namespace

json SummaryJson(const io::CloudSummary& s) {
  json j;
  j["format"] = io::FormatName(s.format);
  j["points"] = s.points;
  if (s.bounds.Empty()) {
    j["bbox"] = nullptr;
  } else {
    j["bbox"] = {{"min", Vec(s.bounds.min)}, {"max", Vec(s.bounds.max)}};
  }
  j["crs"] = s.crs.Describe();
  j["epsg"] = s.crs.epsg;
  j["crs_wkt"] = s.crs.wkt;
  j["linear_unit_m"] = s.crs.linear_unit_m;
  j["vertical_unit_m"] = s.crs.vertical_unit_m;
  j["attributes"] = s.attributes;
  if (s.las) {
    const io::LasHeader& h = s.las->header;
    json vlrs = json::array();
    for (const auto& v : s.las->vlrs) {
      vlrs.push_back({{"user_id", v.user_id},
                      {"record_id", v.record_id},
                      {"bytes", v.data.size()},
                      {"extended", v.extended}});
    }
    j["las"] = {
        {"version", std::to_string(h.version_major) + "." + std::to_string(h.version_minor)},
        {"point_format", h.point_format},
        {"record_length", h.record_length},
        {"scale", h.scale},
        {"offset", h.offset},
        {"header_min", h.min},
        {"header_max", h.max},
        {"software", h.software},
        {"records", vlrs}};
  }
  return j;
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

PoseMetrics MeasurePose(cloud::PointCloud source, cloud::PointCloud target,
                        const MetricsSettings& o, eval::DsmGrid* diff) {
  preprocess::UnifyCrs(source, target, o.unify);
  preprocess::CheckCoordinates(source, "source");
  preprocess::CheckCoordinates(target, "target");
  PoseMetrics m;
  m.nn_rmse = eval::NearestNeighbourRmse(source, target).rmse;
  const eval::NnStats capped = eval::NearestNeighbourRmse(source, target, o.cap);
  m.nn_rmse_capped = capped.rmse;
  m.cap_m = o.cap;
  m.inlier_fraction = capped.inlier_fraction;
  m.dsm_diff = eval::DsmDifference(source, target, o.cell, diff, &m.dsm_common_cells);
  m.dsm_cell_m = o.cell;
  return m;
}

json PoseJson(const PoseMetrics& m) {
  return {{"nn_rmse", m.nn_rmse},
          {"nn_rmse_capped", m.nn_rmse_capped},
          {"cap_m", m.cap_m},
          {"inlier_fraction", m.inlier_fraction},
          {"dsm_diff", Number(m.dsm_diff)},
          {"dsm_cell_m", m.dsm_cell_m},
          {"dsm_common_cells", m.dsm_common_cells}};
}

}  // namespace

PairMetrics ComputeMetrics(const cloud::PointCloud& source, const cloud::PointCloud& target,
                           const MetricsSettings& o) {
  PairMetrics out;
  std::vector<eval::DsmGrid> panels(1);
  out.before = MeasurePose(source, target, o, &panels[0]);
  if (o.transform) {
    cloud::PointCloud moved = source;
    cloud::TransformInPlace(moved, *o.transform);
    moved.crs = target.crs;  // the transform maps into the target's coordinates
    panels.emplace_back();
    out.after = MeasurePose(moved, target, o, &panels[1]);
    out.transform = o.transform;
  }
  if (o.gt) {
    const Eigen::Matrix4d est = o.transform.value_or(Eigen::Matrix4d::Identity());
    const Eigen::Vector3d pivot = cloud::Centroid(source);
    const double unit = target.crs.linear_unit_m > 0 ? target.crs.linear_unit_m : 1.0;
    TruthErrors e;
    e.rre_deg = eval::RotationErrorDeg(est, *o.gt);
    e.rte_m = eval::TranslationErrorM(est, *o.gt, pivot) * unit;
    e.rmse_t = eval::RmseT({est}, {*o.gt}, {pivot});
    e.strict = eval::Success(e.rre_deg, e.rte_m, true);
    e.loose = eval::Success(e.rre_deg, e.rte_m, false);
    out.gt = e;
  }
  if (!o.dsm_png.empty()) {
    eval::WriteDsmDifferencePng(o.dsm_png, panels);
    out.dsm_png = o.dsm_png;
  }
  return out;
}

json MetricsJson(const PairMetrics& m) {
  json j;
  j["before"] = PoseJson(m.before);
  if (m.after) j["after"] = PoseJson(*m.after);
  if (m.transform) j["transform"] = MatrixJson(*m.transform);
  if (m.gt) {
    j["gt"] = {{"rre_deg", m.gt->rre_deg},
               {"rte_m", m.gt->rte_m},
               {"rmse_t", m.gt->rmse_t},
               {"strict", m.gt->strict},
               {"loose", m.gt->loose}};
  }
  if (!m.dsm_png.empty()) j["dsm_png"] = m.dsm_png;
  return j;
}

namespace {

json QualityJson(const Quality& q) {
  json j = {{"verdict", VerdictName(q.verdict)}, {"reasons", q.reasons}, {"solved", q.solved}};
  if (!q.solved) return j;
  j.update({{"inlier_distance_m", q.inlier_distance_m},
            {"overlap", q.overlap},
            {"inliers_before", q.inliers_before},
            {"inliers_after", q.inliers_after},
            {"inlier_rmse_m", Number(q.inlier_rmse_m)},
            {"constraint", q.constraint},
            {"eigenvalues", q.eigenvalues},
            {"weakest", q.weakest},
            {"peak", q.peak},
            {"coarse_margin", Number(q.coarse_margin)}});
  return j;
}

}  // namespace

json RegisterJson(const RegisterResult& r) {
  // Nothing was solved: no transform, no figures that would read like measurements.
  if (!r.quality.solved) {
    return {{"transform", nullptr},
            {"method", MethodName(r.method)},
            {"reprojected", r.reprojected},
            {"quality", QualityJson(r.quality)},
            {"ms", r.ms}};
  }
  json tiles = json::array();
  for (const auto& t : r.tiles) tiles.push_back(TileJson(t));
  json stages = json::object();
  for (const auto& [name, ms] : r.stage_ms) stages[name] = ms;
  return {{"transform", MatrixJson(r.transform)},
          {"scale", r.scale},
          {"scale_ppm", (r.scale - 1) * 1e6},
          {"transform_unrefined", MatrixJson(r.transform_unrefined)},
          {"transform_learned", MatrixJson(r.transform_learned)},
          {"transform_coarse", MatrixJson(r.transform_coarse)},
          {"converged", r.converged},
          {"iterations", r.iterations},
          {"rmse", Number(r.rmse)},
          {"rmse_initial", Number(r.rmse_initial)},
          {"rmse_unrefined", Number(r.rmse_unrefined)},
          {"inliers", r.inliers},
          {"inliers_initial", r.inliers_initial},
          {"reprojected", r.reprojected},
          {"method", MethodName(r.method)},
          {"coarse_applied", r.coarse_applied},
          {"coarse_score", r.coarse_score},
          {"coarse_share", r.coarse_share},
          {"coarse_converged", r.coarse_converged},
          {"learned_accepted", r.learned_accepted},
          {"coarse_searched", r.coarse_searched},
          {"ground_source", r.ground_source},
          {"ground_target", r.ground_target},
          {"ground_kept", r.ground_kept},
          {"surface_matched", r.surface_matched},
          {"tiles", tiles},
          {"quality", QualityJson(r.quality)},
          {"stage_ms", stages},
          {"ms", r.ms}};
}

json PiecewiseJson(const PiecewiseResult& r, const DsmSummary* rigid, const DsmSummary* warped) {
  const CellGrid& g = r.grid;
  json cells = json::array();
  for (const CellResult& c : r.cells) {
    const Eigen::Vector2d centre = g.Centre(c.ix, c.iy);
    json cell = {{"ix", c.ix},
                 {"iy", c.iy},
                 {"centre", {centre.x(), centre.y()}},
                 {"status", CellStatusName(c.status)},
                 {"source_points", c.source_points},
                 {"target_points", c.target_points},
                 {"transform", MatrixJson(c.transform)},
                 {"ms", c.ms}};
    if (!c.reason.empty()) cell["reason"] = c.reason;
    if (c.status != CellStatus::kEmpty) {  // its solve ran
      cell["solved_transform"] = MatrixJson(c.solved);
      cell["verdict"] = VerdictName(c.verdict);
      cell["rmse"] = Number(c.rmse);
      cell["disagreement_m"] = c.disagreement_m;
    }
    const std::size_t k = static_cast<std::size_t>(c.iy) * g.nx + c.ix;
    if (rigid && k < rigid->cell_median_abs_m.size())
      cell["dsm_median_abs_m_rigid"] = Number(rigid->cell_median_abs_m[k]);
    if (warped && k < warped->cell_median_abs_m.size())
      cell["dsm_median_abs_m"] = Number(warped->cell_median_abs_m[k]);
    cells.push_back(cell);
  }
  json j = {{"grid",
             {{"x0", g.x0},
              {"y0", g.y0},
              {"cell_x", g.cell_x},
              {"cell_y", g.cell_y},
              {"nx", g.nx},
              {"ny", g.ny},
              {"margin_m", g.margin_m}}},
            {"solved", r.solved},
            {"rejected", r.rejected},
            {"empty", r.empty},
            {"cells", cells},
            {"ms", r.ms}};
  json stages = json::object();
  for (const auto& [name, ms] : r.stage_ms) stages[name] = ms;
  j["stage_ms"] = stages;
  const auto worst = [](const DsmSummary& d) {
    double w = std::nan("");
    for (double v : d.cell_median_abs_m)
      if (std::isfinite(v) && !(w >= v)) w = v;
    return w;
  };
  if (rigid) {
    j["dsm_median_abs_m_rigid"] = Number(rigid->median_abs_m);
    j["dsm_worst_cell_m_rigid"] = Number(worst(*rigid));
  }
  if (warped) {
    j["dsm_median_abs_m"] = Number(warped->median_abs_m);
    j["dsm_worst_cell_m"] = Number(worst(*warped));
  }
  if (rigid || warped) {
    const DsmSummary& d = warped ? *warped : *rigid;
    j["dsm_source_cells"] = d.a_cells == eval::DsmCells::kMean ? "mean" : "highest";
  }
  return j;
}

json PiecewiseReport(const cloud::PointCloud& source, const cloud::PointCloud& target,
                     const PiecewiseResult& r, const RegisterSettings& s,
                     std::optional<cloud::PointCloud>* warped) {
  if (!r.global.quality.solved) return PiecewiseJson(r);
  *warped = WarpSource(source, target, r, s);
  // A surface model's cells by their mean height: the highest of its noisy samples sits well
  // above the surface, a floor that hid the registration (docs/BENCHMARKS.md, piecewise).
  const eval::DsmCells cells =
      LooksLikeSurfaceModel(source) ? eval::DsmCells::kMean : eval::DsmCells::kHighest;
  const DsmSummary bent = SummariseDsm(**warped, target, r.grid, r.units, 1.0, cells);
  const DsmSummary rigid =
      SummariseDsm(WarpSource(source, target, RigidOf(r), s), target, r.grid, r.units, 1.0, cells);
  return PiecewiseJson(r, &rigid, &bent);
}

std::string PiecewiseSummary(const json& p) {
  const auto metres = [&](const char* key) {
    char t[32];
    if (p.contains(key) && p[key].is_number()) {
      std::snprintf(t, sizeof t, "%.3f m", p[key].get<double>());
      return std::string(t);
    }
    return std::string("n/a");
  };
  char line[320];
  std::snprintf(line, sizeof line,
                "%zu cells (%d solved, %d rejected, %d empty); median |DSM difference| rigid %s "
                "-> piecewise %s, worst cell %s -> %s",
                p.value("cells", json::array()).size(), p.value("solved", 0),
                p.value("rejected", 0), p.value("empty", 0),
                metres("dsm_median_abs_m_rigid").c_str(), metres("dsm_median_abs_m").c_str(),
                metres("dsm_worst_cell_m_rigid").c_str(), metres("dsm_worst_cell_m").c_str());
  return line;
}

json BenchJson(const BenchResult& r) {
  json rows = json::array(), runs = json::array(), cross = json::array();
  for (const auto& m : r.methods) {
    rows.push_back({{"method", m.method},
                    {"pairs", m.pairs},
                    {"strict", m.strict},
                    {"loose", m.loose},
                    {"median_rre_deg", m.median_rre_deg},
                    {"median_rte_m", m.median_rte_m},
                    {"rmse_t", m.rmse_t},
                    {"median_ms", m.median_ms},
                    {"median_scale_error_ppm", m.median_scale_error_ppm}});
  }
  for (const auto& x : r.runs) {
    json run = {{"pair", x.pair},
                {"seed", x.seed},
                {"method", x.method},
                {"rre_deg", x.rre_deg},
                {"rte_m", x.rte_m},
                {"rte_horizontal_m", x.rte_horizontal_m},
                {"rte_vertical_m", x.rte_vertical_m},
                {"scale_error_ppm", x.scale_error_ppm},
                {"scale_ppm", x.scale_ppm},
                {"true_scale_ppm", x.true_scale_ppm},
                {"ms", x.ms}};
    if (x.tiles > 0) {
      run["solve_ms"] = x.solve_ms;
      run["tiles"] = x.tiles;
    }
    if (!x.verdict.empty()) run["verdict"] = x.verdict;
    if (!x.error.empty()) run["error"] = x.error;
    runs.push_back(run);
  }
  for (const auto& c : r.cross) {
    json regions = json::array();
    for (const auto& g : c.regions) {
      regions.push_back(
          {{"region", g.region}, {"nn_rmse", Number(g.nn_rmse)}, {"dsm_diff", Number(g.dsm_diff)}});
    }
    json row = {{"method", c.method},   {"within_1m", c.within_1m},
                {"nn_rmse", c.nn_rmse}, {"dsm_diff", Number(c.dsm_diff)},
                {"ms", c.ms},           {"regions", regions}};
    if (!c.error.empty()) row["error"] = c.error;
    cross.push_back(row);
  }
  json out = {{"protocol", r.protocol},
              {"pairs", r.pairs},
              {"seed", r.seed},
              {"methods", rows},
              {"runs", runs}};
  if (r.protocol == "cross") {
    out["cross"] = cross;
    out["inputs"] = {{"source", r.cross_source}, {"target", r.cross_target}};
  }
  if (r.protocol != "cross" && r.protocol != "scene") {
    out["max_rotation_deg"] = r.max_rotation_deg;
    out["max_translation_m"] = r.max_translation_m;
    out["max_scale_ppm"] = r.max_scale_ppm;
    out["clouds"] = r.clouds;
  }
  return out;
}

}  // namespace lprnet::pipeline
