#include "convert.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "lprnet/pipeline/report.h"

namespace lprnet::server {

pipeline::RegisterSettings ToCore(const v1::RegisterSettings& p) {
  pipeline::RegisterSettings s;
  if (p.has_refine()) s.refine = p.refine();
  if (p.has_learned()) s.learned = p.learned();
  if (p.has_refine_with_ground()) s.refine_with_ground = p.refine_with_ground();
  if (!p.coarse().empty()) s.coarse = p.coarse();
  if (!p.method().empty()) s.method = p.method();
  if (!p.icp_metric().empty()) {
    if (p.icp_metric() != "plane" && p.icp_metric() != "point")
      throw std::invalid_argument("icp_metric must be plane or point, not '" + p.icp_metric() +
                                  "'");
    s.icp.point_to_plane = p.icp_metric() == "plane";
  }
  if (p.has_height_shift()) s.height_shift = p.height_shift();
  if (p.has_remove_ground()) s.remove_ground = p.remove_ground();
  if (p.tile_size_m() < 0 || !std::isfinite(p.tile_size_m()))
    throw std::invalid_argument("tile_size_m must be positive");
  if (p.tile_size_m() > 0) s.tile_size_m = p.tile_size_m();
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

void ToProto(const pipeline::RegisterResult& r, v1::RegisterResponse* out) {
  MatrixToProto(r.transform, out->mutable_transform());
  MatrixToProto(r.transform_unrefined, out->mutable_transform_unrefined());
  MatrixToProto(r.transform_learned, out->mutable_transform_learned());
  out->set_converged(r.converged);
  out->set_iterations(r.iterations);
  out->set_rmse(r.rmse);
  out->set_rmse_initial(r.rmse_initial);
  out->set_rmse_unrefined(r.rmse_unrefined);
  out->set_reprojected(r.reprojected);
  out->set_learned_accepted(r.learned_accepted);
  out->set_ground_source(r.ground_source);
  out->set_ground_target(r.ground_target);
  out->set_ground_kept(r.ground_kept);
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
  out->set_ms(r.ms);
  out->set_report_json(pipeline::RegisterJson(r).dump());
}

}  // namespace lprnet::server
