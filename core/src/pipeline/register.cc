#include "lprnet/pipeline/register.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <memory>
#include <stdexcept>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/crs.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/solve/baselines.h"

namespace lprnet::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

// Keeps the non-ground points (CSF) and counts the ground.
std::size_t RemoveGround(cloud::PointCloud& c, const preprocess::CsfSettings& s) {
  const preprocess::CsfResult r = preprocess::ClothSimulationFilter(c, s);
  std::vector<bool> keep(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) keep[i] = !r.ground[i];
  c.Filter(keep);
  return r.ground_count;
}

// A transform found in metres, expressed in the target's units: S^-1 T S.
Eigen::Matrix4d ToUnits(const Eigen::Matrix4d& t, const preprocess::UnitScale& u) {
  const Eigen::Vector4d s(u.horizontal, u.horizontal, u.vertical, 1.0);
  return s.cwiseInverse().asDiagonal() * t * s.asDiagonal();
}

// The start the chain refines, verified after refinement rather than by the correlation alone:
// the delivered pose, each yaw peak and, when the correlation is weak, yaws of +-10..30 deg
// about the delivered pose, each refined by a quick ICP on the 1 m voxels. The refined pose
// that puts most of the source within 0.5 m of the target wins (the delivered pose on ties):
// on 60 heterogeneous pairs 88 % / 95 % -> 93 % / 100 % strict / loose (docs/BENCHMARKS.md).
struct VerifiedStart {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  std::size_t candidate = 0;  // 0: the delivered pose
};

template <class Check>
VerifiedStart VerifyStarts(const cloud::PointCloud& sd, const cloud::PointCloud& td,
                           const solve::CoarseResult& c, const RegisterSettings& s,
                           const Check& check) {
  std::vector<Eigen::Matrix4d> starts = {Eigen::Matrix4d::Identity()};
  for (const auto& k : c.candidates) starts.push_back(k.transform);
  if (c.score < s.coarse_confident) {
    const Eigen::Vector3d centre = cloud::Centroid(sd);
    for (double yaw : {-30.0, -20.0, -10.0, 10.0, 20.0, 30.0}) {
      starts.push_back(cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), yaw * M_PI / 180, centre,
                                              Eigen::Vector3d::Zero()));
    }
  }
  solve::IcpSettings quick = s.icp;
  quick.max_distance_m = {8.0, 4.0, 2.0, 1.0};
  quick.max_points = 5000;
  quick.patience = 3;  // a ranking, not the final pose: stop once it stops improving
  quick.cancel = s.cancel;
  const solve::IcpTarget prepared(td);
  VerifiedStart best;
  double best_share = -1;
  for (std::size_t k = 0; k < starts.size(); ++k) {
    check();
    const Eigen::Matrix4d refined = solve::RefineIcp(sd, prepared, starts[k], quick).transform;
    const double share = solve::ShareWithin(sd, prepared, refined, 0.5);
    if (share > best_share + 1e-9) {
      best_share = share;
      best.transform = refined;
      best.candidate = k;
    }
  }
  return best;
}

}  // namespace

// The candidate agreeing with most tiles (RRE and RTE at each tile's centre within bounds)
// wins; its supporters are averaged (chordal mean of rotations, translation fitted at their
// centres). A wrong tile cannot move the result.
Eigen::Matrix4d CombineTiles(std::vector<TileResult>& tiles,
                             const std::vector<Eigen::Vector3d>& centres, double max_deg,
                             double max_m) {
  if (tiles.empty() || tiles.size() != centres.size()) {
    throw std::invalid_argument("CombineTiles needs one centre per tile (and at least one tile)");
  }
  const std::size_t n = tiles.size();
  std::size_t best = 0, best_support = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t support = 0;
    for (std::size_t j = 0; j < n; ++j) {
      support +=
          eval::RotationErrorDeg(tiles[i].transform, tiles[j].transform) < max_deg &&
          eval::TranslationErrorM(tiles[i].transform, tiles[j].transform, centres[j]) < max_m;
    }
    if (support > best_support ||
        (support == best_support && tiles[i].mismatch_final < tiles[best].mismatch_final)) {
      best = i;
      best_support = support;
    }
  }
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  std::vector<std::size_t> members;
  for (std::size_t j = 0; j < n; ++j) {
    tiles[j].inlier =
        eval::RotationErrorDeg(tiles[best].transform, tiles[j].transform) < max_deg &&
        eval::TranslationErrorM(tiles[best].transform, tiles[j].transform, centres[j]) < max_m;
    if (!tiles[j].inlier) continue;
    members.push_back(j);
    sum += tiles[j].transform.topLeftCorner<3, 3>();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d r = svd.matrixU() * svd.matrixV().transpose();
  if (r.determinant() < 0) {
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = -1;
    r = svd.matrixU() * d * svd.matrixV().transpose();
  }
  // Each supporter says where its centre goes; the translation fits those with rotation r.
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (std::size_t j : members) {
    const Eigen::Vector3d& c = centres[j];
    const Eigen::Vector3d moved =
        tiles[j].transform.topLeftCorner<3, 3>() * c + tiles[j].transform.topRightCorner<3, 1>();
    t += moved - r * c;
  }
  t /= static_cast<double>(members.size());
  Eigen::Matrix4d out = Eigen::Matrix4d::Identity();
  out.topLeftCorner<3, 3>() = r;
  out.topRightCorner<3, 1>() = t;
  return out;
}

RegisterResult Register(const cloud::PointCloud& source_in, const cloud::PointCloud& target_in,
                        const model::Model& model, const RegisterSettings& s) {
  const auto start = Clock::now();
  RegisterResult r;
  cloud::PointCloud source, target;
  source.xyz = source_in.xyz;  // coordinates only: attributes are not needed to solve
  source.crs = source_in.crs;
  target.xyz = target_in.xyz;
  target.crs = target_in.crs;
  // fmr / pointnetlk are the learned chain run with a shared-MLP model (the caller passes it).
  const bool variant = s.method == "fmr" || s.method == "pointnetlk";
  const bool lprnet = s.method == "lprnet" || variant;
  if (!lprnet && std::find(solve::BaselineNames().begin(), solve::BaselineNames().end(),
                           s.method) == solve::BaselineNames().end()) {
    throw std::invalid_argument("unknown method '" + s.method +
                                "' (lprnet, fmr, pointnetlk, icp, icp-plane, gicp, ndt, "
                                "fpfh-ransac, robust-icp)");
  }
  const bool learned = (s.learned || variant) && lprnet;
  r.method = s.method;
  const auto check = [&s] {
    if (s.cancel && s.cancel->load()) throw Cancelled();
  };
  auto t = Clock::now();
  const preprocess::UnifyReport unify = preprocess::UnifyCrs(source, target, s.unify);
  r.reprojected = unify.reprojected;
  r.stage_ms.emplace_back("unify", MsSince(t));
  r.rmse_initial = eval::NearestNeighbourRmse(source, target, 1.0).rmse;
  check();
  Eigen::Matrix4d coarse = Eigen::Matrix4d::Identity();
  if (s.coarse != "off") {
    if (s.coarse != "auto" && s.coarse != "height")
      throw std::invalid_argument("coarse must be auto, height or off, not '" + s.coarse + "'");
    t = Clock::now();
    const cloud::PointCloud sd = preprocess::VoxelDownsample(source, 1.0);
    const cloud::PointCloud td = preprocess::VoxelDownsample(target, 1.0);
    solve::CoarseSettings cs = s.coarse_settings;
    cs.cancel = s.cancel;
    const solve::CoarseResult c = solve::CoarseAlign(sd, td, cs);
    check();
    r.coarse_score = c.score;
    const bool verified = s.coarse == "auto" && s.coarse_verify;
    if (s.coarse == "height") {
      coarse = c.transform;
      r.coarse_applied = true;
    } else if (!verified) {
      // The best peak, kept only when it clearly improves on the delivered pose.
      cloud::PointCloud moved = sd;
      cloud::TransformInPlace(moved, c.transform);
      const double before = eval::NearestNeighbourRmse(sd, td, 1.0).inlier_fraction;
      const double after = eval::NearestNeighbourRmse(moved, td, 1.0).inlier_fraction;
      r.coarse_applied = after > before + 0.1;
      if (r.coarse_applied) coarse = c.transform;
    } else {
      r.stage_ms.emplace_back("coarse", MsSince(t));
      t = Clock::now();
      const VerifiedStart v = VerifyStarts(sd, td, c, s, check);
      coarse = v.transform;
      r.coarse_applied = v.candidate > 0;
    }
    cloud::TransformInPlace(source, coarse);
    r.transform_coarse = ToUnits(coarse, unify.target_units);
    r.stage_ms.emplace_back(verified ? "verify" : "coarse", MsSince(t));
  }
  check();
  if (s.crop_to_overlap) {
    t = Clock::now();
    preprocess::CropToOverlap(source, target, s.overlap);
    r.stage_ms.emplace_back("crop", MsSince(t));
  }
  const std::size_t min_points = static_cast<std::size_t>(model.config().input_points);
  check();
  // The refinement may keep the ground the learned solve does without (a flag): shared
  // terrain pins the height and tilt of surface-model sources.
  cloud::PointCloud source_all, target_all;
  if (s.refine_with_ground && s.remove_ground) {
    source_all = source;
    target_all = target;
  }
  if (s.remove_ground) {
    t = Clock::now();
    cloud::PointCloud source_ng = source, target_ng = target;
    const std::size_t gs = RemoveGround(source_ng, s.csf);
    check();
    const std::size_t gt = RemoveGround(target_ng, s.csf);
    // Mostly-ground areas (fields, car parks) leave too little to solve on: keep the ground
    // there rather than fail, and say so.
    const std::size_t enough = 4 * model.Grouping().groups;
    if (source_ng.size() >= enough && target_ng.size() >= enough) {
      source = std::move(source_ng);
      target = std::move(target_ng);
      r.ground_source = gs;
      r.ground_target = gt;
    } else {
      r.ground_kept = true;
    }
    r.stage_ms.emplace_back("ground", MsSince(t));
  }
  if (source.size() < model.Grouping().groups || target.size() < model.Grouping().groups) {
    throw std::invalid_argument(
        "too few points left to register after cropping and ground removal (" +
        std::to_string(source.size()) + " source, " + std::to_string(target.size()) + " target)");
  }
  // Tiles over the target's footprint; each solved on its own.
  t = Clock::now();
  preprocess::TileSettings ts;
  ts.size = s.tile_size_m;
  const auto rects = preprocess::MakeTileGrid(target.ComputeBounds(), ts);
  const auto target_members = preprocess::AssignToTiles(target, rects);
  const auto source_members = preprocess::AssignToTiles(source, rects);
  std::vector<Eigen::Vector3d> centres;
  auto solve_tile = [&](const cloud::PointCloud& src, const cloud::PointCloud& dst,
                        const preprocess::TileRect& rect) {
    check();
    const solve::IclkResult tile =
        solve::RegisterIclk(model, src, dst, Eigen::Matrix4d::Identity(), s.iclk);
    TileResult tr;
    tr.rect = rect;
    tr.source_points = src.size();
    tr.target_points = dst.size();
    tr.transform = tile.transform;
    tr.iterations = tile.iterations;
    tr.converged = tile.converged;
    tr.mismatch_initial = tile.mismatch_initial;
    tr.mismatch_final = tile.mismatch_final;
    r.iterations += tile.iterations;
    r.tiles.push_back(tr);
    centres.push_back(cloud::Centroid(dst));
  };
  for (std::size_t k = 0; learned && k < rects.size(); ++k) {
    if (target_members[k].size() < min_points || source_members[k].size() < min_points) continue;
    solve_tile(preprocess::Subset(source, source_members[k]),
               preprocess::Subset(target, target_members[k]), rects[k]);
  }
  if (learned && r.tiles.empty()) {
    // Too small to tile: one solve over everything.
    const cloud::Bounds b = target.ComputeBounds();
    preprocess::TileRect whole;
    whole.xmin = b.min.x();
    whole.ymin = b.min.y();
    whole.xmax = b.max.x();
    whole.ymax = b.max.y();
    solve_tile(source, target, whole);
  }
  Eigen::Matrix4d metric = learned ? CombineTiles(r.tiles, centres, s.consensus_deg, s.consensus_m)
                                   : Eigen::Matrix4d::Identity();
  r.converged = std::all_of(r.tiles.begin(), r.tiles.end(),
                            [](const TileResult& x) { return !x.inlier || x.converged; });
  if (learned) r.stage_ms.emplace_back("solve", MsSince(t));
  cloud::PointCloud moved = source;
  cloud::TransformInPlace(moved, metric);
  r.rmse_unrefined = eval::NearestNeighbourRmse(moved, target, 1.0).rmse;
  // A consensus that fits the clouds worse than leaving them alone is not used: without a
  // majority of agreeing tiles, or with a higher capped NN-RMSE, the start stays the identity.
  const std::size_t inliers = static_cast<std::size_t>(
      std::count_if(r.tiles.begin(), r.tiles.end(), [](const TileResult& x) { return x.inlier; }));
  const double rmse_start = eval::NearestNeighbourRmse(source, target, 1.0).rmse;
  r.learned_accepted = learned && 2 * inliers > r.tiles.size() && r.rmse_unrefined <= rmse_start;
  r.transform_learned = ToUnits(metric * coarse, unify.target_units);
  if (!r.learned_accepted) metric = Eigen::Matrix4d::Identity();
  r.transform_unrefined = ToUnits(metric * coarse, unify.target_units);
  check();
  const bool all = s.refine_with_ground && s.remove_ground && !r.ground_kept;
  if (!lprnet) {
    // A comparison method in place of the learned solve (on the same preprocessed clouds).
    t = Clock::now();
    const solve::BaselineResult b =
        solve::RunBaseline(s.method, all ? source_all : source, all ? target_all : target,
                           Eigen::Matrix4d::Identity(), s.baseline);
    metric = b.transform;
    r.iterations += b.iterations;
    r.converged = b.converged;
    moved = source;
    cloud::TransformInPlace(moved, metric);
    r.stage_ms.emplace_back(s.method, MsSince(t));
  }
  // Only the global baseline is refined further; the others are refinements themselves.
  if (s.refine && (lprnet || s.method == "fpfh-ransac")) {
    t = Clock::now();
    solve::IcpSettings icp_settings = s.icp;
    icp_settings.cancel = s.cancel;
    solve::IcpResult icp = solve::RefineIcp(source, target, metric, icp_settings);
    // The whole target is searched by the fine gates and every height-shift round: prepared once.
    std::unique_ptr<solve::IcpTarget> whole;
    if (all || s.height_shift)
      whole = std::make_unique<solve::IcpTarget>(all ? target_all : target);
    if (all) {
      // Then the fine gates again with the ground: structure found the pose, shared terrain
      // pins its height and tilt (ICP on ground from the start slides along flat terrain).
      solve::IcpSettings fine = icp_settings;
      fine.max_distance_m = {1.0, 0.5, 0.3};
      const int before = icp.iterations;
      icp = solve::RefineIcp(source_all, *whole, icp.transform, fine);
      icp.iterations += before;
    }
    for (int round = 0; s.height_shift && round < s.height_shift_rounds; ++round) {
      // ICP on flat, sparsely built tiles can stop 0.5 m off with the rotation right; the
      // height rasters of the whole clouds say where the shift belongs, ICP then settles it.
      const cloud::PointCloud& hs = all ? source_all : source;
      const cloud::PointCloud& ht = all ? target_all : target;
      const Eigen::Vector2d d = solve::HeightShift(hs, ht, icp.transform, 0.25, s.height_reach_m);
      if (d.squaredNorm() == 0) break;
      Eigen::Matrix4d moved_start = icp.transform;
      moved_start(0, 3) += d.x();
      moved_start(1, 3) += d.y();
      solve::IcpSettings fine = icp_settings;
      fine.max_distance_m = {0.5, 0.3};
      const int before = icp.iterations;
      icp = solve::RefineIcp(hs, *whole, moved_start, fine);
      icp.iterations += before;
      r.height_shift_m += d.norm();
    }
    check();
    metric = icp.transform;
    r.iterations += icp.iterations;
    moved = source;
    cloud::TransformInPlace(moved, metric);
    r.stage_ms.emplace_back("refine", MsSince(t));
  }
  r.rmse = eval::NearestNeighbourRmse(moved, target, 1.0).rmse;
  r.transform = ToUnits(metric * coarse, unify.target_units);
  r.ms = MsSince(start);
  return r;
}

cloud::PointCloud Fuse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                       const Eigen::Matrix4d& transform, const RegisterSettings& s) {
  cloud::PointCloud moved = source;
  if (!source.crs.Empty() && !target.crs.Empty() && !io::CrsEquivalent(source.crs, target.crs)) {
    io::Reproject(moved, target.crs);  // the transform is defined after reprojection
  } else if (!s.unify.force && source.crs.Empty() != target.crs.Empty()) {
    throw std::invalid_argument("one cloud has no CRS; fusing needs both or --force-crs");
  }
  cloud::TransformInPlace(moved, transform);
  moved.crs = target.crs;
  cloud::PointCloud fused = target;
  fused.Append(moved);  // ground points were never removed from these copies
  fused.crs = target.crs;
  return fused;
}

}  // namespace lprnet::pipeline
