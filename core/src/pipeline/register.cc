#include "lprnet/pipeline/register.h"

#include <Eigen/LU>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <stdexcept>
#include <unordered_set>

#include "../common/centred_kdtree.h"
#include "../eval/nn_tree.h"
#include "../solve/icp_tree.h"
#include "lprnet/cloud/large_buffer.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/crs.h"

namespace lprnet::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

// One table per enum: the name each value has on the command line and the wire.
template <class E>
using Names = std::vector<std::pair<E, const char*>>;

const Names<Method>& MethodNames() {
  static const Names<Method> names = {{Method::kLprnet, "lprnet"},
                                      {Method::kFmr, "fmr"},
                                      {Method::kPointNetLk, "pointnetlk"},
                                      {Method::kIcp, "icp"},
                                      {Method::kIcpPlane, "icp-plane"},
                                      {Method::kGicp, "gicp"},
                                      {Method::kNdt, "ndt"},
                                      {Method::kFpfhRansac, "fpfh-ransac"},
                                      {Method::kRobustIcp, "robust-icp"}};
  return names;
}
const Names<CoarseMode>& CoarseNames() {
  static const Names<CoarseMode> names = {
      {CoarseMode::kAuto, "auto"}, {CoarseMode::kOff, "off"}, {CoarseMode::kFallback, "fallback"}};
  return names;
}
const Names<solve::IcpMetric>& MetricNames() {
  static const Names<solve::IcpMetric> names = {{solve::IcpMetric::kPlane, "plane"},
                                                {solve::IcpMetric::kPoint, "point"}};
  return names;
}
const Names<SurfaceMatch>& SurfaceMatchNames() {
  static const Names<SurfaceMatch> names = {
      {SurfaceMatch::kAuto, "auto"}, {SurfaceMatch::kOn, "on"}, {SurfaceMatch::kOff, "off"}};
  return names;
}

const Names<TransformKind>& TransformNames() {
  static const Names<TransformKind> names = {{TransformKind::kRigid, "rigid"},
                                             {TransformKind::kSimilarity, "similarity"}};
  return names;
}

template <class E>
E Parse(const Names<E>& names, const std::string& name, const char* what) {
  std::string valid;
  for (const auto& [value, text] : names) {
    if (name == text) return value;
    valid += (valid.empty() ? "" : ", ") + std::string(text);
  }
  throw std::invalid_argument(std::string(what) + " must be one of " + valid + ", not '" + name +
                              "'");
}

template <class E>
const char* NameOf(const Names<E>& names, E value) {
  for (const auto& [v, text] : names)
    if (v == value) return text;
  return "?";
}

// Poses of the verification this far apart are different answers.
constexpr double kDistinctDeg = 2.0, kDistinctM = 1.0;

// The assessment's plane neighbourhoods and its moves of the pose.
constexpr int kConstraintNeighbours = 30;
constexpr std::size_t kConstraintPoints = 5000;
constexpr double kPeakShiftM = 2.0, kPeakYawDeg = 3.0;

// A refinement of a verified learned start that moves it further than this slid, not polished.
constexpr double kLearnedSlideDeg = 5.0, kLearnedSlideM = 1.0;

// The NN-RMSE figures' sample (every bench tile is smaller: all its points count).
constexpr std::size_t kNnPoints = 250000;
// NN distances beyond this count as this much (partial overlap), metres.
constexpr double kNnCap = 1.0;

// Shifts of +-shift along x and y, and +-yaw about the vertical through the pivot.
std::vector<Eigen::Matrix4d> PeakMoves(const Eigen::Vector3d& pivot, double shift, double yaw_deg) {
  std::vector<Eigen::Matrix4d> moves;
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(shift, 0, 0), Eigen::Vector3d(-shift, 0, 0),
                                   Eigen::Vector3d(0, shift, 0), Eigen::Vector3d(0, -shift, 0)}) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topRightCorner<3, 1>() = d;
    moves.push_back(m);
  }
  for (double a : {yaw_deg, -yaw_deg}) {
    moves.push_back(cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), a * M_PI / 180, pivot,
                                           Eigen::Vector3d::Zero()));
  }
  return moves;
}

// A direction of se(3) (rotation x radius, translation) in words: its dominant part and axis.
std::string DescribeDirection(const Eigen::Matrix<double, 6, 1>& v) {
  if (!(v.norm() > 0)) return "undetermined (too few plane pairs)";
  const bool rotation = v.head<3>().norm() > v.tail<3>().norm();
  const Eigen::Vector3d a = (rotation ? v.head<3>() : v.tail<3>()).normalized();
  char text[96];
  std::snprintf(text, sizeof text, "%s along (%.2f, %.2f, %.2f)",
                rotation ? "rotation" : "translation", a.x(), a.y(), a.z());
  return text;
}

// Share of the source's occupied cells (moved by t) that the target occupies or borders.
double FootprintOverlap(const cloud::PointCloud& source, const cloud::PointCloud& target,
                        const Eigen::Matrix4d& t, double cell) {
  if (source.empty() || target.empty()) return 0;
  const Eigen::Vector3d origin = cloud::Centroid(target);
  // Cells relative to the target's centroid (coordinates are bounded by CheckCoordinates).
  const auto cell_of = [&](const Eigen::Vector3d& p) {
    return std::make_pair(static_cast<int64_t>(std::floor((p.x() - origin.x()) / cell)),
                          static_cast<int64_t>(std::floor((p.y() - origin.y()) / cell)));
  };
  std::unordered_set<int64_t> covered, source_cells;  // covered: the target's cells grown by one
  for (const auto& p : target.xyz) {
    const auto [i, j] = cell_of(p);
    for (int64_t di = -1; di <= 1; ++di)
      for (int64_t dj = -1; dj <= 1; ++dj) covered.insert(cloud::PackCell(i + di, j + dj));
  }
  const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
  const Eigen::Vector3d tr = t.topRightCorner<3, 1>();
  for (const auto& p : source.xyz) {
    const auto [i, j] = cell_of(r * p + tr);
    source_cells.insert(cloud::PackCell(i, j));
  }
  std::size_t hit = 0;
  for (int64_t key : source_cells) hit += covered.count(key);
  return static_cast<double>(hit) / static_cast<double>(source_cells.size());
}

double MsSince(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

std::optional<solve::Baseline> BaselineOf(Method m) {
  switch (m) {
    case Method::kIcp:
      return solve::Baseline::kIcp;
    case Method::kIcpPlane:
      return solve::Baseline::kIcpPlane;
    case Method::kGicp:
      return solve::Baseline::kGicp;
    case Method::kNdt:
      return solve::Baseline::kNdt;
    case Method::kFpfhRansac:
      return solve::Baseline::kFpfhRansac;
    case Method::kRobustIcp:
      return solve::Baseline::kRobustIcp;
    default:
      return std::nullopt;
  }
}

// The non-ground points (CSF) of a cloud of coordinates; `ground` counts the others.
cloud::PointCloud NonGround(const cloud::PointCloud& c, const preprocess::CsfSettings& s,
                            std::size_t* ground) {
  const preprocess::CsfResult r = preprocess::ClothSimulationFilter(c, s);
  cloud::PointCloud out;
  out.crs = c.crs;
  out.xyz.reserve(c.size() - r.ground_count);
  for (std::size_t i = 0; i < c.size(); ++i)
    if (!r.ground[i]) out.xyz.push_back(c.xyz[i]);
  *ground = r.ground_count;
  return out;
}

// Nothing (or too little) of a side is left to register, e.g. clouds that do not overlap as
// delivered: `--coarse fallback` searches then, every other mode reports it.
class TooFewPointsLeft : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// The state the stages hand on. Clouds are unified (one CRS, metres); `source` has been moved
// by `coarse`, and `start` is the pose (on top of it) refinement begins from.
class Chain {
 public:
  Chain(const RegisterSettings& s, const solve::LearnedSolver* learned)
      : s_(s), solver_(learned), baseline_(BaselineOf(s.method)) {}

  RegisterResult Run(const cloud::PointCloud& source, const cloud::PointCloud& target) {
    const auto start = Clock::now();
    r_.method = s_.method;
    surface_source_ = LooksLikeSurfaceModel(source);
    Timed("unify", [&] { Unify(source, target); });
    if (s_.refuse_distant_footprints && !source.crs.Empty() && !target.crs.Empty() &&
        FootprintsApart(source.crs)) {
      r_.ms = MsSince(start);
      return std::move(r_);
    }
    if (s_.coarse == CoarseMode::kAuto) Coarse();
    if (s_.crop_to_overlap)
      Timed("crop", [&] { preprocess::CropToOverlap(source_, target_, s_.overlap); });
    if (s_.target_surface_m > 0)
      Timed("surface", [&] { target_ = preprocess::UpperSurface(target_, s_.target_surface_m); });
    if (s_.remove_ground) Timed("ground", [&] { Ground(); });
    CheckEnough();
    if (LearnedStage()) Timed("solve", [&] { Learned(); });
    Measure();
    if (baseline_) Timed(MethodName(s_.method), [&] { Baseline(); });
    if (s_.refine && (!baseline_ || *baseline_ == solve::Baseline::kFpfhRansac))
      Timed("refine", [&] { Refine(); });
    if (s_.refine && !baseline_ && MatchesHeights(source))
      Timed("surface_match", [&] { MatchHeights(); });
    Finish();
    Timed("quality", [&] { Assess(); });
    r_.ms = MsSince(start);
    return std::move(r_);
  }

 private:
  template <class Fn>
  void Timed(const std::string& name, Fn fn) {
    Check();
    const auto t = Clock::now();
    fn();
    r_.stage_ms.emplace_back(name, MsSince(t));
  }
  void Check() const {
    if (s_.cancel && s_.cancel->load()) throw Cancelled();
  }
  // Coordinates only: attributes are not needed to solve.
  void Unify(const cloud::PointCloud& source, const cloud::PointCloud& target) {
    cloud::CopyLarge(source.xyz, source_.xyz);
    source_.crs = source.crs;
    cloud::CopyLarge(target.xyz, target_.xyz);
    target_.crs = target.crs;
    const preprocess::UnifyReport u = preprocess::UnifyCrs(source_, target_, s_.unify);
    preprocess::CheckCoordinates(source_, "source", s_.limits);
    preprocess::CheckCoordinates(target_, "target", s_.limits);
    r_.reprojected = u.reprojected;
    units_ = u.target_units;
    // The samples the coarse stage searches on and the footprint overlap is measured on (each
    // on every core).
    sd_ = preprocess::VoxelDownsample(source_, s_.verify.voxel_m);
    td_ = preprocess::VoxelDownsample(target_, s_.verify.voxel_m);
  }

  // Both clouds carry a CRS, so coordinates are places: a gap wider than the clouds themselves
  // is not an offset any search should bridge (different sites, or a wrong CRS).
  bool FootprintsApart(const cloud::Crs& given) {
    const cloud::Bounds a = source_.ComputeBounds(), b = target_.ComputeBounds();
    const double gx = std::max({0.0, a.min.x() - b.max.x(), b.min.x() - a.max.x()});
    const double gy = std::max({0.0, a.min.y() - b.max.y(), b.min.y() - a.max.y()});
    const double gap = std::hypot(gx, gy);
    const double reach = std::max(std::hypot(a.max.x() - a.min.x(), a.max.y() - a.min.y()),
                                  std::hypot(b.max.x() - b.min.x(), b.max.y() - b.min.y()));
    if (!(gap > reach)) return false;
    const auto box = [](const cloud::Bounds& x) {
      char t[160];
      std::snprintf(t, sizeof t, "x %.1f..%.1f, y %.1f..%.1f", x.min.x(), x.max.x(), x.min.y(),
                    x.max.y());
      return std::string(t);
    };
    char gap_text[64], reach_text[64];
    std::snprintf(gap_text, sizeof gap_text, "%.0f m", gap);
    std::snprintf(reach_text, sizeof reach_text, "%.0f m", reach);
    Quality& q = r_.quality;
    q.solved = false;
    q.inlier_distance_m = s_.quality.inlier_distance_m;
    q.reasons.push_back("the footprints do not overlap: source " + box(a) + ", target " + box(b) +
                        " in " + Describe(target_.crs) + " (source given in " + Describe(given) +
                        "), " + gap_text + " apart, more than the clouds' extent (" + reach_text +
                        ") that the coarse search reaches");
    Judge(q, s_.quality);
    return true;
  }
  // One line: a pretty-printed WKT's runs of white space become one space.
  static std::string Describe(const cloud::Crs& crs) {
    std::string d;
    for (char c : crs.Describe()) {
      const bool space = std::isspace(static_cast<unsigned char>(c)) != 0;
      if (!space || (!d.empty() && d.back() != ' ')) d += space ? ' ' : c;
    }
    return d.size() > 80 ? d.substr(0, 77) + "..." : d;
  }

  void Coarse() {
    solve::CoarseResult c;
    Timed("coarse", [&] {
      solve::CoarseSettings cs = s_.coarse_settings;
      cs.cancel = s_.cancel;
      c = solve::CoarseAlign(sd_, td_, cs);
    });
    r_.coarse_score = c.score;
    Timed("verify", [&] { Verify(sd_, td_, c); });
    cloud::TransformInPlace(source_, coarse_);
  }

  // The start is verified after refinement, not by the correlation alone: a wrong peak can
  // correlate best (docs/BENCHMARKS.md, the retired unverified variant).
  void Verify(const cloud::PointCloud& sd, const cloud::PointCloud& td,
              const solve::CoarseResult& c) {
    std::vector<Eigen::Matrix4d> starts = {Eigen::Matrix4d::Identity()};
    for (const auto& k : c.candidates) starts.push_back(k.transform);
    if (c.score < s_.verify.confident) {
      const Eigen::Vector3d centre = cloud::Centroid(sd);
      for (double yaw : s_.verify.extra_yaws_deg) {
        starts.push_back(cloud::RigidAboutPivot(Eigen::Vector3d::UnitZ(), yaw * M_PI / 180, centre,
                                                Eigen::Vector3d::Zero()));
      }
    }
    solve::IcpSettings quick = s_.verify.Quick(s_.icp);
    quick.cancel = s_.cancel;
    const solve::IcpTarget prepared(td);
    double best = -1;
    std::vector<std::pair<Eigen::Matrix4d, double>> refined_starts;
    for (std::size_t k = 0; k < starts.size(); ++k) {
      Check();
      const solve::IcpResult refined = solve::RefineIcp(sd, prepared, starts[k], quick);
      const double share = solve::ShareWithin(sd, prepared, refined.transform, s_.verify.within_m);
      refined_starts.emplace_back(refined.transform, share);
      if (share > best + 1e-9) {
        best = share;
        coarse_ = refined.transform;
        r_.coarse_applied = k > 0;
        r_.coarse_converged = refined.converged;
      }
    }
    r_.coarse_share = best;
    // A runner-up that explains nearly as much at another pose makes the winner a coin toss
    // (repetitive rows of houses, a mirrored or unrelated source).
    const Eigen::Vector3d pivot = cloud::Centroid(sd);
    double runner_up = 0;
    for (const auto& [t, share] : refined_starts) {
      if (eval::RotationErrorDeg(t, coarse_) > kDistinctDeg ||
          eval::TranslationErrorM(t, coarse_, pivot) > kDistinctM)
        runner_up = std::max(runner_up, share);
    }
    r_.quality.coarse_margin = best - runner_up;
  }

  void Ground() {
    std::size_t gs = 0, gt = 0;
    cloud::PointCloud source_ng = NonGround(source_, s_.csf, &gs);
    Check();
    cloud::PointCloud target_ng = NonGround(target_, s_.csf, &gt);
    if (source_ng.size() < s_.min_points_without_ground ||
        target_ng.size() < s_.min_points_without_ground) {
      r_.ground_kept = true;
      return;
    }
    // The fine ICP gates and the learned solve may use the ground ICP's first pass does without.
    ground_pass_ = s_.refine_with_ground;
    if (ground_pass_ || (LearnedStage() && s_.learned_with_ground)) {
      source_all_ = std::move(source_);
      target_all_ = std::move(target_);
    }
    source_ = std::move(source_ng);
    target_ = std::move(target_ng);
    r_.ground_source = gs;
    r_.ground_target = gt;
  }

  void CheckEnough() const {
    if (source_.size() < s_.min_points || target_.size() < s_.min_points) {
      throw TooFewPointsLeft(
          "too few points left to register after cropping and ground removal (" +
          std::to_string(source_.size()) + " source, " + std::to_string(target_.size()) +
          " target; at least " + std::to_string(s_.min_points) + " each)" +
          (s_.coarse == CoarseMode::kOff && s_.crop_to_overlap
               ? "; with the coarse search off the clouds must overlap as delivered"
               : ""));
    }
  }

  bool LearnedStage() const { return solver_ && (s_.learned || IsLearnedVariant(s_.method)); }

  // Tiles over the target's footprint, each solved on its own, then their robust consensus;
  // used as the start only when a majority agrees and it fits better than the coarse pose.
  void Learned() {
    const bool with_ground = s_.learned_with_ground && !source_all_.empty();
    const cloud::PointCloud& source = with_ground ? source_all_ : source_;
    // A surface model against the LiDAR's upper surface: with the ground, like with like
    // (docs/BENCHMARKS.md; on the non-ground points it did worse, session 12).
    cloud::PointCloud upper;
    if (surface_source_ && s_.learned_target_surface_m > 0)
      upper = preprocess::UpperSurface(with_ground ? target_all_ : target_,
                                       s_.learned_target_surface_m);
    const cloud::PointCloud& target = !upper.empty() ? upper : with_ground ? target_all_ : target_;
    preprocess::TileSettings ts;
    ts.size = s_.tile_size_m;
    const auto rects = preprocess::MakeTileGrid(target.ComputeBounds(), ts);
    const auto target_members = preprocess::AssignToTiles(target, rects);
    const auto source_members = preprocess::AssignToTiles(source, rects);
    std::vector<std::size_t> solved;  // the tiles with enough points a side
    const std::size_t min_points = solver_->MinTilePoints();
    for (std::size_t k = 0; k < rects.size(); ++k) {
      if (target_members[k].size() >= min_points && source_members[k].size() >= min_points)
        solved.push_back(k);
    }
    std::vector<Eigen::Vector3d> centres(solved.size());
    std::vector<solve::IclkResult> results;
    if (!solved.empty()) {
      results = solver_->SolveTiles(
          solved.size(),
          [&](std::size_t i) {
            const std::size_t k = solved[i];
            solve::TilePair tile{preprocess::Subset(source, source_members[k]),
                                 preprocess::Subset(target, target_members[k])};
            centres[i] = cloud::Centroid(tile.target);
            return tile;
          },
          s_.iclk, cloud::DefaultThreads(), [&] { Check(); });
      for (const std::size_t k : solved) {
        TileResult& tr = r_.tiles.emplace_back();
        tr.rect = rects[k];
        tr.source_points = source_members[k].size();
        tr.target_points = target_members[k].size();
      }
    } else {  // too small to tile: one solve over everything
      Check();
      results.push_back(solver_->Solve(source, target, Eigen::Matrix4d::Identity(), s_.iclk));
      const cloud::Bounds b = target.ComputeBounds();
      TileResult& tr = r_.tiles.emplace_back();
      tr.rect.xmin = b.min.x();
      tr.rect.ymin = b.min.y();
      tr.rect.xmax = b.max.x();
      tr.rect.ymax = b.max.y();
      tr.source_points = source.size();
      tr.target_points = target.size();
      centres.push_back(cloud::Centroid(target));
    }
    for (std::size_t k = 0; k < results.size(); ++k) {
      TileResult& tr = r_.tiles[k];
      tr.transform = results[k].transform;
      tr.iterations = results[k].iterations;
      tr.converged = results[k].converged;
      tr.mismatch_initial = results[k].mismatch_initial;
      tr.mismatch_final = results[k].mismatch_final;
      r_.iterations += results[k].iterations;
    }
    const Eigen::Matrix4d consensus =
        CombineTiles(r_.tiles, centres, s_.consensus_deg, s_.consensus_m);
    learned_ = consensus;
    const auto inliers = static_cast<std::size_t>(std::count_if(
        r_.tiles.begin(), r_.tiles.end(), [](const TileResult& t) { return t.inlier; }));
    // Every point counts, those beyond the cap at the cap: the capped RMSE alone is over the
    // points within it, so a start far off that leaves most points out can score below a right
    // consensus whose noisy points all count (hetero pair 34 was lost so; docs/BENCHMARKS.md).
    const auto truncated = [](const eval::NnStats& n) {
      return n.inlier_fraction * n.rmse * n.rmse + (1 - n.inlier_fraction) * kNnCap * kNnCap;
    };
    r_.learned_accepted = 2 * inliers > r_.tiles.size() &&
                          truncated(Nn(consensus)) <= truncated(Nn(Eigen::Matrix4d::Identity()));
    if (r_.learned_accepted) start_ = consensus;
  }

  // The figures before solving, on the points the chain solves on (at the delivered pose: the
  // coarse motion undone) and where refinement starts.
  void Measure() {
    const eval::NnStats initial = Nn(coarse_.inverse());
    r_.rmse_initial = initial.counted > 0 ? initial.rmse : std::nan("");
    r_.inliers_initial = initial.inlier_fraction;
    const eval::NnStats unrefined = Nn(start_);
    r_.rmse_unrefined = unrefined.counted > 0 ? unrefined.rmse : std::nan("");
  }

  // A comparison method in place of the learned solve, on the same preprocessed clouds (with
  // the ground where the chain's refinement would use it).
  void Baseline() {
    const bool all = ground_pass_;
    const solve::BaselineResult b = solve::RunBaseline(
        *baseline_, all ? source_all_ : source_, all ? target_all_ : target_, start_, s_.baseline);
    start_ = b.transform;  // where ICP starts after the global method
    final_ = b.transform;
    r_.iterations += b.iterations;
    converged_ = b.converged;
  }

  // ICP on the non-ground points, then its fine gates with the ground: structure finds the pose,
  // shared terrain pins its height and tilt (ICP on ground from the start slides along it).
  void Refine() {
    solve::IcpSettings icp = s_.icp;
    icp.cancel = s_.cancel;
    // The scale only where the ground is matched too: the non-ground points alone (often a few
    // thousand canopy points) let it run away, each tree's nearest points lying inside it
    // (traced: one pair to -2.2 % from a true +0.26 %; docs/BENCHMARKS.md).
    const bool similarity = s_.transform == TransformKind::kSimilarity;
    const bool all = ground_pass_;
    // `polish`: from a verified learned start, a non-ground pass that moves it beyond the
    // learned solve's own error is dropped and the ground pass starts from it instead (surface
    // pair 22: 332 non-ground points on a flat tile slid a 0.3 deg start to 90 deg).
    auto refine_from = [&](const Eigen::Matrix4d& from, bool polish) {
      solve::IcpSettings pass = icp;
      pass.estimate_scale = similarity && !all;
      solve::IcpResult out = solve::RefineIcp(source_, Prepared(), from, pass);
      r_.iterations += out.iterations;
      if (polish && all &&
          (eval::RotationErrorDeg(out.transform, from) > kLearnedSlideDeg ||
           eval::TranslationErrorM(out.transform, from, cloud::Centroid(source_)) >
               kLearnedSlideM)) {
        out.transform = from;
      }
      if (all) {
        Check();
        pass.estimate_scale = similarity;
        pass.max_distance_m = s_.ground_gates_m;
        out = solve::RefineIcp(source_all_, PreparedAll(), out.transform, pass);
        r_.iterations += out.iterations;
      }
      Check();
      return out;
    };
    solve::IcpResult out = refine_from(start_, r_.learned_accepted);
    // A learned start is verified as the coarse candidates are: refined from the coarse pose as
    // well, the one that explains more of the source wins (the tile guard alone let one of 60
    // heterogeneous pairs go 15 deg / 9 m off; docs/BENCHMARKS.md, issue 12).
    if (r_.learned_accepted) {
      const solve::IcpResult plain = refine_from(Eigen::Matrix4d::Identity(), false);
      const cloud::PointCloud& src = all ? source_all_ : source_;
      const solve::IcpTarget& dst = all ? PreparedAll() : Prepared();
      const double d = s_.verify.within_m;
      if (solve::ShareWithin(src, dst, plain.transform, d) >
          solve::ShareWithin(src, dst, out.transform, d)) {
        out = plain;
        r_.learned_accepted = false;
        start_ = Eigen::Matrix4d::Identity();
        const eval::NnStats unrefined = Nn(start_);
        r_.rmse_unrefined = unrefined.counted > 0 ? unrefined.rmse : std::nan("");
      }
    }
    final_ = out.transform;
    converged_ = out.converged;
  }

  // Heights against the target's DSM, ground included (it is part of both surfaces).
  // kAuto: a surface model (no LiDAR attributes) that is dense enough for its heights to
  // resolve edges; sparse sources stay with ICP's planes (measured, docs/BENCHMARKS.md).
  bool MatchesHeights(const cloud::PointCloud& given) const {
    if (s_.surface_match != SurfaceMatch::kAuto) return s_.surface_match == SurfaceMatch::kOn;
    const cloud::PointCloud& src = ground_pass_ ? source_all_ : source_;
    return LooksLikeSurfaceModel(given) &&
           solve::PointsPerSquareMetre(src) >= s_.surface.min_density;
  }

  void MatchHeights() {
    const bool all = ground_pass_;
    solve::SurfaceMatchSettings ss = s_.surface;
    ss.cancel = s_.cancel;
    ss.estimate_scale = s_.transform == TransformKind::kSimilarity;
    const solve::SurfaceMatchResult m = solve::MatchSurface(
        all ? source_all_ : source_, all ? target_all_ : target_, final_ ? *final_ : start_, ss);
    r_.iterations += m.iterations;
    r_.surface_matched = true;
    final_ = m.transform;
    converged_ = m.converged;  // it delivers the transform now
  }

  // The figures of the verdict, on the points the last ICP fitted (the ground too when the
  // fine gates used it) and, for the overlap, the whole unified clouds.
  void Assess() {
    Quality& q = r_.quality;
    q.solved = true;
    const double d = s_.quality.inlier_distance_m;
    q.inlier_distance_m = d;
    const bool all = ground_pass_;
    const cloud::PointCloud& src = all ? source_all_ : source_;
    // Wider neighbourhoods than ICP's: the planes' noise would otherwise lift the smallest
    // eigenvalue of a single roof to that of a weakly pinned scene. The figures below are on
    // the same evenly strided points (at most 20 000, as ICP's); the constraint, an average
    // over pairs, on every fourth of them (their planes' PCA is most of this stage's cost).
    const solve::IcpTarget fitted(all ? PreparedAll() : Prepared(), kConstraintNeighbours);
    q.inliers_before = solve::ShareWithin(src, fitted, coarse_.inverse(), d);
    const solve::Inliers after = solve::InliersWithin(src, fitted, *final_, d);
    q.inliers_after = after.share;
    q.inlier_rmse_m = after.rmse_m;
    const solve::PoseConstraint pc =
        solve::ConstrainPose(src, fitted, *final_, d, kConstraintPoints);
    q.constraint = pc.eigenvalues(0);
    q.eigenvalues.assign(pc.eigenvalues.data(), pc.eigenvalues.data() + 6);
    q.weakest = DescribeDirection(pc.weakest);
    // The least the share falls when the pose moves by a few inlier distances or degrees: a
    // pinned pose loses its structure's inliers in every direction.
    const double share = after.share;
    const Eigen::Vector3d pivot = cloud::Centroid(src);
    double least = 1;
    for (const Eigen::Matrix4d& move : PeakMoves(pivot, kPeakShiftM, kPeakYawDeg)) {
      const double moved = solve::ShareWithin(src, fitted, move * *final_, d);
      least = std::min(least, share > 0 ? std::max(0.0, share - moved) / share : 0.0);
    }
    q.peak = least;
    q.overlap = FootprintOverlap(sd_, td_, *final_ * coarse_, s_.quality.footprint_cell_m);
    Judge(q, s_.quality);
  }

  void Finish() {
    if (!final_) {  // nothing refined: the learned start (or the coarse pose) is the answer
      final_ = start_;
      converged_ = std::all_of(r_.tiles.begin(), r_.tiles.end(),
                               [](const TileResult& t) { return !t.inlier || t.converged; });
      converged_ = converged_ && !r_.tiles.empty();
    }
    const eval::NnStats after = Nn(*final_);
    r_.rmse = after.counted > 0 ? after.rmse : std::nan("");
    r_.inliers = after.inlier_fraction;
    r_.converged = converged_;
    r_.transform = preprocess::TransformFromMetres(*final_ * coarse_, units_);
    r_.scale = eval::ScaleOf(r_.transform);
    r_.transform_unrefined = preprocess::TransformFromMetres(start_ * coarse_, units_);
    r_.transform_learned = preprocess::TransformFromMetres(learned_ * coarse_, units_);
    r_.transform_coarse = preprocess::TransformFromMetres(coarse_, units_);
  }

  // NN-RMSE (1 m cap) of the solved source moved by `t` against the solved target, on an evenly
  // strided sample, every (n / kNnPoints)-th (the same points for every figure): on a survey block
  // each figure over every point was a second of queries and the RMSE moves by well under 1 %.
  eval::NnStats Nn(const Eigen::Matrix4d& t) const {
    cloud::PointCloud moved;
    const std::size_t stride = std::max<std::size_t>(1, source_.size() / kNnPoints);
    moved.xyz.reserve(source_.size() / stride + 1);
    for (std::size_t i = 0; i < source_.size(); i += stride) moved.xyz.push_back(source_.xyz[i]);
    cloud::TransformInPlace(moved, t);
    // target_ no longer changes once the solve begins: one tree serves every measurement.
    return eval::NearestNeighbourRmse(moved, target_, solve::TreeOf(Prepared()), kNnCap);
  }

  const RegisterSettings& s_;
  const solve::LearnedSolver* solver_;
  const std::optional<solve::Baseline> baseline_;
  RegisterResult r_;
  preprocess::UnitScale units_;
  // The clouds with their ground (kept for the ground pass or the learned solve), and whether
  // the refinement's fine gates use them.
  cloud::PointCloud source_, target_, source_all_, target_all_;
  bool ground_pass_ = false;
  bool surface_source_ = false;  // the given source looks like a surface model
  cloud::PointCloud sd_, td_;    // voxel samples of the unified clouds, before cropping
  Eigen::Matrix4d coarse_ = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d learned_ = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d start_ = Eigen::Matrix4d::Identity();
  std::optional<Eigen::Matrix4d> final_;
  bool converged_ = false;
  // target_ and target_all_ no longer change once the solve begins: one k-d tree each serves
  // ICP, the NN-RMSE figures and the verdict (on a survey block the trees are most of the
  // cost of those stages). Built on first use.
  const solve::IcpTarget& Prepared() const {
    if (!prepared_) prepared_ = std::make_unique<solve::IcpTarget>(target_);
    return *prepared_;
  }
  const solve::IcpTarget& PreparedAll() const {
    if (!prepared_all_) prepared_all_ = std::make_unique<solve::IcpTarget>(target_all_);
    return *prepared_all_;
  }
  mutable std::unique_ptr<solve::IcpTarget> prepared_, prepared_all_;
};

}  // namespace

Method ParseMethod(const std::string& name) { return Parse(MethodNames(), name, "method"); }
const char* MethodName(Method m) { return NameOf(MethodNames(), m); }
CoarseMode ParseCoarseMode(const std::string& name) { return Parse(CoarseNames(), name, "coarse"); }
const char* CoarseModeName(CoarseMode m) { return NameOf(CoarseNames(), m); }
solve::IcpMetric ParseIcpMetric(const std::string& name) {
  return Parse(MetricNames(), name, "icp_metric");
}
const char* IcpMetricName(solve::IcpMetric m) { return NameOf(MetricNames(), m); }
SurfaceMatch ParseSurfaceMatch(const std::string& name) {
  return Parse(SurfaceMatchNames(), name, "surface_match");
}
const char* SurfaceMatchName(SurfaceMatch m) { return NameOf(SurfaceMatchNames(), m); }
TransformKind ParseTransformKind(const std::string& name) {
  return Parse(TransformNames(), name, "transform");
}

bool LooksLikeSurfaceModel(const cloud::PointCloud& source) {
  const bool intensity = std::any_of(source.intensity.begin(), source.intensity.end(),
                                     [](uint16_t v) { return v != 0; });
  const bool returns = std::any_of(source.number_of_returns.begin(), source.number_of_returns.end(),
                                   [](uint8_t n) { return n > 1; });
  return !intensity && !returns;
}
bool IsLearnedVariant(Method m) { return m == Method::kFmr || m == Method::kPointNetLk; }

solve::IcpSettings VerifySettings::Quick(const solve::IcpSettings& icp) const {
  solve::IcpSettings quick = icp;
  quick.max_distance_m = gates_m;
  quick.max_points = max_points;
  quick.patience = patience;
  return quick;
}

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
  const auto agree = [&](std::size_t i, std::size_t j) {
    return eval::RotationErrorDeg(tiles[i].transform, tiles[j].transform) < max_deg &&
           eval::TranslationErrorM(tiles[i].transform, tiles[j].transform, centres[j]) < max_m;
  };
  std::size_t best = 0, best_support = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t support = 0;
    for (std::size_t j = 0; j < n; ++j) support += agree(i, j);
    if (support > best_support ||
        (support == best_support && tiles[i].mismatch_final < tiles[best].mismatch_final)) {
      best = i;
      best_support = support;
    }
  }
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  std::vector<std::size_t> members;
  for (std::size_t j = 0; j < n; ++j) {
    tiles[j].inlier = agree(best, j);
    if (!tiles[j].inlier) continue;
    members.push_back(j);
    sum += tiles[j].transform.topLeftCorner<3, 3>();
  }
  const Eigen::Matrix3d r = cloud::NearestRotation(sum);
  // Each supporter says where its centre goes; the translation fits those with rotation r.
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (std::size_t j : members) {
    const Eigen::Vector3d& c = centres[j];
    t += tiles[j].transform.topLeftCorner<3, 3>() * c + tiles[j].transform.topRightCorner<3, 1>() -
         r * c;
  }
  t /= static_cast<double>(members.size());
  Eigen::Matrix4d out = Eigen::Matrix4d::Identity();
  out.topLeftCorner<3, 3>() = r;
  out.topRightCorner<3, 1>() = t;
  return out;
}

RegisterResult Register(const cloud::PointCloud& source, const cloud::PointCloud& target,
                        const RegisterSettings& s, const solve::LearnedSolver* learned) {
  const bool learned_stage =
      IsLearnedVariant(s.method) || (s.learned && s.method == Method::kLprnet);
  if (learned_stage && !learned) {
    throw std::invalid_argument(std::string("method ") + MethodName(s.method) +
                                (s.learned ? " with the learned stage" : "") +
                                " needs a model (a learned solver)");
  }
  // A classical chain ignores a solver it was handed: its results never depend on a model.
  const solve::LearnedSolver* solver = learned_stage ? learned : nullptr;
  if (s.coarse != CoarseMode::kFallback) return Chain(s, solver).Run(source, target);
  RegisterSettings first = s, searched = s;
  first.coarse = CoarseMode::kOff;
  searched.coarse = CoarseMode::kAuto;
  const auto start = Clock::now();
  RegisterResult r;
  try {
    r = Chain(first, solver).Run(source, target);
  } catch (const TooFewPointsLeft&) {
    // No overlap as delivered: only the search can tell where the source lies.
    RegisterResult alt = Chain(searched, solver).Run(source, target);
    alt.coarse_searched = true;
    alt.ms = MsSince(start);
    return alt;
  }
  if (!r.quality.solved || AtLeast(r.quality.verdict, Verdict::kGood)) return r;
  // Not good from the delivered (or learned) start: the coarse search as well, and the result
  // with the better verdict, on a tie the one that explains more of the source, is delivered.
  RegisterResult alt = Chain(searched, solver).Run(source, target);
  const Verdict a = alt.quality.verdict, b = r.quality.verdict;
  const bool better = alt.quality.solved && AtLeast(a, b) &&
                      (!AtLeast(b, a) || alt.quality.inliers_after > r.quality.inliers_after);
  alt.coarse_searched = r.coarse_searched = true;
  alt.ms = r.ms = r.ms + alt.ms;  // what the call cost
  return better ? alt : r;
}

cloud::PointCloud SourceInTargetCrs(const cloud::PointCloud& source,
                                    const cloud::PointCloud& target, const RegisterSettings& s) {
  cloud::PointCloud moved = source;
  if (!source.crs.Empty() && !target.crs.Empty() && !io::CrsEquivalent(source.crs, target.crs)) {
    io::Reproject(moved, target.crs);
  } else if (!s.unify.force && source.crs.Empty() != target.crs.Empty()) {
    throw std::invalid_argument(
        "one cloud has no CRS; moving it onto the other needs both or "
        "--force-crs");
  }
  return moved;
}

cloud::PointCloud FuseMoved(const cloud::PointCloud& moved, const cloud::PointCloud& target) {
  cloud::PointCloud fused = target;
  fused.Append(moved);  // ground points were never removed from these copies
  fused.crs = target.crs;
  return fused;
}

cloud::PointCloud Fuse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                       const Eigen::Matrix4d& transform, const RegisterSettings& s) {
  cloud::PointCloud moved = SourceInTargetCrs(source, target, s);
  cloud::TransformInPlace(moved, transform);
  return FuseMoved(moved, target);
}

}  // namespace lprnet::pipeline
