#include "lprnet/pipeline/piecewise.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/crs.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/solve/surface.h"

namespace lprnet::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const std::size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double upper = v[h];
  if (v.size() % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(v.begin(), v.begin() + h));
}

// The mean of nearby transforms: matrices averaged about `pivot`, then the linear part
// projected back onto a scaled rotation (the mean of rotations a fraction of a degree apart is
// not one). About the pivot, not the origin: that projection's change of a few 1e-6 would move
// georeferenced coordinates (millions of metres) by metres.
Eigen::Matrix4d MeanTransform(const std::vector<Eigen::Matrix4d>& ts,
                              const Eigen::Vector3d& pivot) {
  Eigen::Matrix4d to = Eigen::Matrix4d::Identity(), from = Eigen::Matrix4d::Identity();
  to.topRightCorner<3, 1>() = -pivot;
  from.topRightCorner<3, 1>() = pivot;
  Eigen::Matrix4d sum = Eigen::Matrix4d::Zero();
  for (const auto& t : ts) sum += to * t * from;
  sum /= static_cast<double>(ts.size());
  const Eigen::Matrix3d a = sum.topLeftCorner<3, 3>();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d r = svd.matrixU() * svd.matrixV().transpose();
  if (r.determinant() < 0) {
    Eigen::Matrix3d u = svd.matrixU();
    u.col(2) *= -1;
    r = u * svd.matrixV().transpose();
  }
  const double scale = std::cbrt(std::abs(a.determinant()));
  Eigen::Matrix4d out = Eigen::Matrix4d::Identity();
  out.topLeftCorner<3, 3>() = scale * r;
  out.topRightCorner<3, 1>() = sum.topRightCorner<3, 1>();
  return from * out * to;
}

// Where two neighbouring cells must agree: the middle of their shared edge (a corner for
// diagonal neighbours), at the height of the cells' points.
Eigen::Vector3d SharedPoint(const CellGrid& g, int i, int j, int ni, int nj, double z) {
  const Eigen::Vector2d a = g.Centre(i, j), b = g.Centre(ni, nj);
  const Eigen::Vector2d m = 0.5 * (a + b);
  return {m.x(), m.y(), z};
}

Eigen::Vector3d Move(const Eigen::Matrix4d& t, const Eigen::Vector3d& p) {
  return t.topLeftCorner<3, 3>() * p + t.topRightCorner<3, 1>();
}

// Metres from file units: FromMetres / TransformFromMetres with the reciprocal factors.
preprocess::UnitScale InverseUnits(const preprocess::UnitScale& u) {
  return {1 / u.horizontal, 1 / u.vertical};
}

// Coordinates on a grid of 1/1024 m: such a value is exact as a float32 offset from any whole
// metre within 16 km, which is how the wire carries points (offsets from a chunk's rounded
// centre), so a replica solves exactly what a local run solves (and the two fields agree to
// the last bit, not only to ICP's tolerance: a cell may have two minima a few cm apart).
void SnapToWireGrid(cloud::PointCloud& c) {
  for (auto& p : c.xyz) p = (p * 1024.0).array().round() / 1024.0;
}

void ToFileUnits(RegisterResult& r, const preprocess::UnitScale& u) {
  for (Eigen::Matrix4d* t :
       {&r.transform, &r.transform_unrefined, &r.transform_learned, &r.transform_coarse}) {
    *t = preprocess::TransformFromMetres(*t, u);
  }
}

}  // namespace

const char* CellStatusName(CellStatus s) {
  switch (s) {
    case CellStatus::kSolved:
      return "solved";
    case CellStatus::kRejected:
      return "rejected";
    case CellStatus::kEmpty:
      return "empty";
  }
  return "empty";
}

CellGrid PlanCells(const cloud::Bounds& footprint, double cell_m, double margin_m) {
  if (!(cell_m > 0) || !std::isfinite(cell_m))
    throw std::invalid_argument("the piecewise cell size must be a positive number of metres");
  if (!(margin_m >= 0)) throw std::invalid_argument("the piecewise margin must not be negative");
  if (footprint.Empty()) throw std::invalid_argument("no points to lay cells over");
  CellGrid g;
  const double w = footprint.max.x() - footprint.min.x(), h = footprint.max.y() - footprint.min.y();
  // Counted in double first: a tiny cell over a wide block must not overflow an int.
  const double nx = std::max(1.0, std::round(w / cell_m)),
               ny = std::max(1.0, std::round(h / cell_m));
  if (!(nx * ny <= 1e5)) {
    throw std::invalid_argument("piecewise cells of " + std::to_string(cell_m) +
                                " m would make more than 100000 cells");
  }
  g.nx = static_cast<int>(nx);
  g.ny = static_cast<int>(ny);
  g.x0 = footprint.min.x();
  g.y0 = footprint.min.y();
  g.cell_x = std::max(w / g.nx, 1e-6);
  g.cell_y = std::max(h / g.ny, 1e-6);
  g.margin_m = margin_m;
  return g;
}

CellField::CellField(CellGrid grid, Eigen::Matrix4d global, std::vector<Eigen::Matrix4d> cells)
    : grid_(grid), global_(global), cells_(std::move(cells)) {
  if (cells_.size() != static_cast<std::size_t>(grid_.nx) * grid_.ny)
    throw std::invalid_argument("a cell field needs one transform per cell");
}

Eigen::Matrix4d CellField::Blend(const Eigen::Vector3d& p) const {
  if (cells_.empty()) return global_;
  // Bilinear in the cells' centres, by where the globally registered point lies; clamped, so
  // the outer half-cells take their edge's transforms.
  const Eigen::Vector3d q = Move(global_, p);
  const auto axis = [](double v, double origin, double cell, int n, int* i0, double* f) {
    double u = (v - origin) / cell - 0.5;
    u = std::clamp(u, 0.0, static_cast<double>(n - 1));
    *i0 = std::min(static_cast<int>(std::floor(u)), std::max(0, n - 2));
    *f = n > 1 ? u - *i0 : 0.0;
  };
  int ix, iy;
  double fx, fy;
  axis(q.x(), grid_.x0, grid_.cell_x, grid_.nx, &ix, &fx);
  axis(q.y(), grid_.y0, grid_.cell_y, grid_.ny, &iy, &fy);
  const auto at = [&](int i, int j) -> const Eigen::Matrix4d& {
    return cells_[static_cast<std::size_t>(std::min(j, grid_.ny - 1)) * grid_.nx +
                  std::min(i, grid_.nx - 1)];
  };
  return (1 - fx) * (1 - fy) * at(ix, iy) + fx * (1 - fy) * at(ix + 1, iy) +
         (1 - fx) * fy * at(ix, iy + 1) + fx * fy * at(ix + 1, iy + 1);
}

Eigen::Vector3d CellField::Apply(const Eigen::Vector3d& p) const { return Move(Blend(p), p); }

void CellField::ApplyInPlace(cloud::PointCloud& c) const {
  cloud::ParallelFor(cloud::DefaultThreads(), cloud::DefaultThreads(), [&](std::size_t part) {
    const std::size_t n = c.size(), parts = cloud::DefaultThreads();
    for (std::size_t i = n * part / parts; i < n * (part + 1) / parts; ++i)
      c.xyz[i] = Apply(c.xyz[i]);
  });
}

std::vector<std::vector<std::size_t>> CellMembers(const cloud::PointCloud& c, const CellGrid& g) {
  preprocess::TileSettings ts;
  ts.count_x = g.nx;
  ts.count_y = g.ny;
  ts.overlap = g.margin_m;
  cloud::Bounds area;
  area.Extend({g.x0, g.y0, 0});
  area.Extend({g.x0 + g.nx * g.cell_x, g.y0 + g.ny * g.cell_y, 0});
  return preprocess::AssignToTiles(c, preprocess::MakeTileGrid(area, ts));
}

PiecewiseSettings PiecewiseSettings::From(const RegisterSettings& chain, double cell_m) {
  PiecewiseSettings p;
  p.cell_m = cell_m;
  p.global = chain;
  p.cell = chain;
  // The whole-block solve puts every cell within its deformation of the answer (decimetres to
  // a metre or two at a bending block's edges): no search, and gates that start at 2 m.
  p.cell.coarse = CoarseMode::kOff;
  // A photogrammetric block has one scale error: the whole-block solve finds it (the cells'
  // lever arms are too short to), each cell refines the pose on top of it.
  p.cell.transform = TransformKind::kRigid;
  p.cell.refuse_distant_footprints = false;
  std::vector<double> gates;
  for (double gate : chain.icp.max_distance_m)
    if (gate <= 2.0) gates.push_back(gate);
  if (!gates.empty()) p.cell.icp.max_distance_m = gates;
  return p;
}

void CombineCells(const CellGrid& g, const Eigen::Matrix4d& global,
                  const std::vector<CellSolve>& solves, const PiecewiseSettings& s,
                  PiecewiseResult* out) {
  const std::size_t n = static_cast<std::size_t>(g.nx) * g.ny;
  if (solves.size() != n) throw std::invalid_argument("CombineCells needs one solve per cell");
  out->grid = g;
  out->cells.assign(n, CellResult{});
  std::vector<Eigen::Matrix4d> full(n, global);
  std::vector<double> height(n, 0);
  for (std::size_t k = 0; k < n; ++k) {
    CellResult& c = out->cells[k];
    const CellSolve& cs = solves[k];
    c.ix = static_cast<int>(k % g.nx);
    c.iy = static_cast<int>(k / g.nx);
    c.source_points = cs.source_points;
    c.target_points = cs.target_points;
    c.ms = cs.ms;
    height[k] = cs.height;
    if (!cs.ran) {
      c.status = CellStatus::kEmpty;
      c.reason = cs.reason;
      continue;
    }
    c.verdict = cs.result.quality.verdict;
    c.rmse = cs.result.rmse;
    full[k] = cs.result.transform * global;
    c.solved = full[k];
    if (!cs.result.quality.solved || cs.result.quality.verdict == Verdict::kFailed) {
      c.status = CellStatus::kRejected;
      c.reason = cs.result.quality.reasons.empty() ? "its verdict is failed"
                                                   : "failed: " + cs.result.quality.reasons[0];
    } else {
      c.status = CellStatus::kSolved;
    }
  }
  const auto neighbours = [&](std::size_t k) {
    std::vector<std::size_t> nb;
    const int i = static_cast<int>(k % g.nx), j = static_cast<int>(k / g.nx);
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const int a = i + di, b = j + dj;
        if ((di || dj) && a >= 0 && b >= 0 && a < g.nx && b < g.ny)
          nb.push_back(static_cast<std::size_t>(b) * g.nx + a);
      }
    return nb;
  };
  const Eigen::Matrix4d back = global.inverse();  // target frame -> the delivered source
  const auto disagreement = [&](std::size_t k) {
    std::vector<double> d;
    const int i = static_cast<int>(k % g.nx), j = static_cast<int>(k / g.nx);
    for (std::size_t m : neighbours(k)) {
      if (out->cells[m].status != CellStatus::kSolved) continue;
      const Eigen::Vector3d p =
          SharedPoint(g, i, j, static_cast<int>(m % g.nx), static_cast<int>(m / g.nx),
                      0.5 * (height[k] + height[m]));
      // The point as the globally registered source has it: both transforms act on the
      // delivered source, so pull it back through the global pose first.
      const Eigen::Vector3d src = Move(back, p);
      d.push_back((Move(full[k], src) - Move(full[m], src)).norm());
    }
    return d.empty() ? 0.0 : Median(d);
  };
  // Worst first: one bad cell raises its neighbours' medians too, so only the worst is
  // rejected before the others are judged again.
  // The bound grows with the block's own typical disagreement: a bending block's rigid cells
  // differ at their borders by what one rigid transform per cell cannot follow (a drift's
  // shear), which is no sign of a bad cell.
  double bound = s.max_disagreement_m;
  for (;;) {
    std::vector<double> all;
    for (std::size_t k = 0; k < n; ++k) {
      if (out->cells[k].status != CellStatus::kSolved) continue;
      out->cells[k].disagreement_m = disagreement(k);
      all.push_back(out->cells[k].disagreement_m);
    }
    if (all.empty()) break;
    bound = std::max(s.max_disagreement_m, s.disagreement_factor * Median(all));
    double worst = bound;
    std::size_t worst_k = n;
    for (std::size_t k = 0; k < n; ++k) {
      if (out->cells[k].status == CellStatus::kSolved && out->cells[k].disagreement_m > worst) {
        worst = out->cells[k].disagreement_m;
        worst_k = k;
      }
    }
    if (worst_k == n) break;
    CellResult& c = out->cells[worst_k];
    c.status = CellStatus::kRejected;
    char why[160];
    std::snprintf(why, sizeof why,
                  "disagrees with its neighbours: their shared borders %.2f m apart (median; at "
                  "most %.2f m)",
                  worst, bound);
    c.reason = why;
  }
  // Fill from the kept neighbours, growing outwards; nothing kept anywhere: the global pose.
  std::vector<bool> known(n);
  for (std::size_t k = 0; k < n; ++k) known[k] = out->cells[k].status == CellStatus::kSolved;
  const bool any = std::find(known.begin(), known.end(), true) != known.end();
  for (std::size_t k = 0; k < n; ++k)
    if (!known[k]) full[k] = global;
  while (any) {
    std::vector<std::pair<std::size_t, Eigen::Matrix4d>> filled;
    for (std::size_t k = 0; k < n; ++k) {
      if (known[k]) continue;
      std::vector<Eigen::Matrix4d> around;
      for (std::size_t m : neighbours(k))
        if (known[m]) around.push_back(full[m]);
      if (around.empty()) continue;
      // About the cell's centre as the delivered source has it.
      const Eigen::Vector2d c = g.Centre(static_cast<int>(k % g.nx), static_cast<int>(k / g.nx));
      const Eigen::Vector3d pivot = Move(back, Eigen::Vector3d(c.x(), c.y(), height[k]));
      filled.emplace_back(k, MeanTransform(around, pivot));
    }
    if (filled.empty()) break;
    for (auto& [k, t] : filled) {
      full[k] = t;
      known[k] = true;
    }
  }
  out->solved = out->rejected = out->empty = 0;
  for (std::size_t k = 0; k < n; ++k) {
    out->cells[k].transform = full[k];
    switch (out->cells[k].status) {
      case CellStatus::kSolved:
        ++out->solved;
        break;
      case CellStatus::kRejected:
        ++out->rejected;
        break;
      case CellStatus::kEmpty:
        ++out->empty;
        break;
    }
  }
  out->field = CellField(g, global, full);
}

UnifiedPair UnifyPair(const cloud::PointCloud& source, const cloud::PointCloud& target,
                      const RegisterSettings& s) {
  UnifiedPair p{source, target, {}};
  p.units = preprocess::UnifyCrs(p.source, p.target, s.unify).target_units;
  preprocess::CheckCoordinates(p.source, "source", s.limits);
  preprocess::CheckCoordinates(p.target, "target", s.limits);
  SnapToWireGrid(p.source);
  SnapToWireGrid(p.target);
  return p;
}

RegisterSettings ForUnified(const RegisterSettings& s) {
  RegisterSettings u = s;
  u.unify = preprocess::UnifySettings{};
  u.unify.force = true;  // one frame already (samples and cells carry no CRS)
  return u;
}

RegisterSettings WholeBlockSettings(const UnifiedPair& pair, const PiecewiseSettings& s) {
  RegisterSettings global = ForUnified(s.global);
  // A similarity's scale on a surface-model block comes from its heights (ICP's matched points
  // barely see it), so the choice is made on the full source; rigid solves keep their chain.
  if (global.transform == TransformKind::kSimilarity &&
      global.surface_match == SurfaceMatch::kAuto && LooksLikeSurfaceModel(pair.source) &&
      solve::PointsPerSquareMetre(pair.source) >= global.surface.min_density)
    global.surface_match = SurfaceMatch::kOn;
  return global;
}

std::pair<cloud::PointCloud, cloud::PointCloud> GlobalClouds(const UnifiedPair& p,
                                                             const PiecewiseSettings& s) {
  if (!(s.global_voxel_m > 0)) return {p.source, p.target};
  std::pair<cloud::PointCloud, cloud::PointCloud> out{
      preprocess::VoxelDownsample(p.source, s.global_voxel_m),
      preprocess::VoxelDownsample(p.target, s.global_voxel_m)};
  SnapToWireGrid(out.first);
  SnapToWireGrid(out.second);
  return out;
}

CellPlan PlanCellsOf(const UnifiedPair& p, const Eigen::Matrix4d& global,
                     const PiecewiseSettings& s) {
  CellPlan plan;
  plan.moved = p.source;
  cloud::TransformInPlace(plan.moved, global);
  SnapToWireGrid(plan.moved);
  plan.grid = PlanCells(plan.moved.ComputeBounds(), s.cell_m, s.margin_fraction * s.cell_m);
  plan.source_members = CellMembers(plan.moved, plan.grid);
  plan.target_members = CellMembers(p.target, plan.grid);
  return plan;
}

bool CellClouds(const CellPlan& plan, const UnifiedPair& p, std::size_t k,
                const PiecewiseSettings& s, cloud::PointCloud* source, cloud::PointCloud* target,
                CellSolve* solve) {
  const auto& sm = plan.source_members.at(k);
  const auto& tm = plan.target_members.at(k);
  solve->source_points = sm.size();
  solve->target_points = tm.size();
  solve->height = 0;
  for (std::size_t i : tm) solve->height += p.target.xyz[i].z() / static_cast<double>(tm.size());
  if (sm.size() < s.min_cell_points || tm.size() < s.min_cell_points) {
    solve->reason = "too few points (" + std::to_string(sm.size()) + " source, " +
                    std::to_string(tm.size()) + " target; at least " +
                    std::to_string(s.min_cell_points) + " each)";
    return false;
  }
  *source = preprocess::Subset(plan.moved, sm);
  *target = preprocess::Subset(p.target, tm);

  source->crs = target->crs = cloud::Crs{};
  return true;
}

PiecewiseResult FinishPiecewise(RegisterResult global, const CellPlan* plan,
                                const std::vector<CellSolve>& solves, const PiecewiseSettings& s,
                                const preprocess::UnitScale& units) {
  PiecewiseResult out;
  out.units = units;
  if (plan) CombineCells(plan->grid, global.transform, solves, s, &out);
  out.global = std::move(global);
  ToFileUnits(out.global, units);
  for (CellResult& c : out.cells) {
    c.transform = preprocess::TransformFromMetres(c.transform, units);
    c.solved = preprocess::TransformFromMetres(c.solved, units);
  }
  return out;
}

PiecewiseResult RegisterPiecewise(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                  const PiecewiseSettings& s, const solve::LearnedSolver* learned) {
  const auto start = Clock::now();
  std::vector<std::pair<std::string, double>> stages;
  const auto timed = [&](const std::string& name, auto fn) {
    if (s.global.cancel && s.global.cancel->load()) throw Cancelled();
    const auto t = Clock::now();
    fn();
    stages.emplace_back(name, MsSince(t));
  };
  UnifiedPair pair;
  timed("unify", [&] { pair = UnifyPair(source, target, s.global); });
  const RegisterSettings global = WholeBlockSettings(pair, s), cell = ForUnified(s.cell);
  RegisterResult whole;
  timed("global", [&] {
    const auto [src, dst] = GlobalClouds(pair, s);
    whole = Register(src, dst, global, learned);
  });
  PiecewiseResult out;
  if (!whole.quality.solved) {
    out = FinishPiecewise(std::move(whole), nullptr, {}, s, pair.units);
  } else {
    CellPlan plan;
    timed("plan", [&] { plan = PlanCellsOf(pair, whole.transform, s); });
    std::vector<CellSolve> solves(plan.source_members.size());
    // Cells side by side, one per core: a cell's chain keeps the cores only partly busy (two
    // replicas on two cores solved a 500 m block's cells 1.7x faster than one), and results do
    // not depend on the order.
    timed("cells", [&] {
      cloud::ParallelFor(solves.size(), cloud::DefaultThreads(), [&](std::size_t k) {
        if (s.global.cancel && s.global.cancel->load()) throw Cancelled();
        CellSolve& cs = solves[k];
        cloud::PointCloud src, dst;
        if (!CellClouds(plan, pair, k, s, &src, &dst, &cs)) return;
        const auto t = Clock::now();
        try {
          cs.result = Register(src, dst, cell, learned);
          cs.ran = true;
        } catch (const std::invalid_argument& e) {
          cs.reason = e.what();
        }
        cs.ms = MsSince(t);
      });
    });
    timed("combine",
          [&] { out = FinishPiecewise(std::move(whole), &plan, solves, s, pair.units); });
  }
  out.stage_ms = std::move(stages);
  out.ms = MsSince(start);
  return out;
}

cloud::PointCloud WarpSource(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             const PiecewiseResult& r, const RegisterSettings& s) {
  cloud::PointCloud moved = SourceInTargetCrs(source, target, s);  // the field's frame
  preprocess::FromMetres(moved, InverseUnits(r.units));            // to metres
  r.field.ApplyInPlace(moved);
  preprocess::FromMetres(moved, r.units);
  moved.crs = target.crs;
  return moved;
}

PiecewiseResult RigidOf(const PiecewiseResult& r) {
  PiecewiseResult rigid;
  rigid.units = r.units;
  rigid.grid = r.grid;
  rigid.global = r.global;
  rigid.field =
      CellField(preprocess::TransformFromMetres(r.global.transform, InverseUnits(r.units)));
  return rigid;
}

DsmSummary SummariseDsm(const cloud::PointCloud& a, const cloud::PointCloud& b, const CellGrid& g,
                        const preprocess::UnitScale& u, double raster_m, eval::DsmCells a_cells) {
  DsmSummary out;
  out.a_cells = a_cells;
  eval::DsmGrid diff;
  if (u.horizontal != 1 || u.vertical != 1) {
    cloud::PointCloud am, bm;
    am.xyz = a.xyz;
    bm.xyz = b.xyz;
    preprocess::FromMetres(am, InverseUnits(u));
    preprocess::FromMetres(bm, InverseUnits(u));
    eval::DsmDifference(am, bm, raster_m, &diff, nullptr, a_cells);
  } else {
    eval::DsmDifference(a, b, raster_m, &diff, nullptr, a_cells);
  }
  const std::size_t n = static_cast<std::size_t>(g.nx) * g.ny;
  std::vector<std::vector<double>> per(n);
  std::vector<double> all;
  for (int j = 0; j < diff.height; ++j) {
    for (int i = 0; i < diff.width; ++i) {
      const double d = diff.z[static_cast<std::size_t>(j) * diff.width + i];
      if (!std::isfinite(d)) continue;
      all.push_back(std::abs(d));
      const double x = diff.x0 + (i + 0.5) * diff.cell, y = diff.y0 + (j + 0.5) * diff.cell;
      const int ci = static_cast<int>(std::floor((x - g.x0) / g.cell_x));
      const int cj = static_cast<int>(std::floor((y - g.y0) / g.cell_y));
      if (ci >= 0 && cj >= 0 && ci < g.nx && cj < g.ny)
        per[static_cast<std::size_t>(cj) * g.nx + ci].push_back(std::abs(d));
    }
  }
  out.median_abs_m = Median(all);
  for (auto& v : per) out.cell_median_abs_m.push_back(Median(std::move(v)));
  return out;
}

}  // namespace lprnet::pipeline
