// Piecewise registration of blocks that bend (issue 13): one rigid (or similarity) solve of the
// whole block, then one per cell of a grid over it, neighbours cross-checked, and a smooth
// field that blends the cells' transforms between their centres.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/unify.h"

namespace lprnet::pipeline {

/// The cells: nx x ny equal rectangles of about the asked size over the globally registered
/// source's footprint, each solved on its points grown by `margin_m` on every side.
struct CellGrid {
  double x0 = 0, y0 = 0;          ///< South-west corner (unified frame, metres).
  double cell_x = 0, cell_y = 0;  ///< Cell edges.
  int nx = 0, ny = 0;
  double margin_m = 0;
  Eigen::Vector2d Centre(int ix, int iy) const {
    return {x0 + (ix + 0.5) * cell_x, y0 + (iy + 0.5) * cell_y};
  }
};

/// Equal cells of about `cell_m` (at least one a side) over the footprint's x/y.
CellGrid PlanCells(const cloud::Bounds& footprint, double cell_m, double margin_m);

/// A cell's outcome: kSolved (its own transform, kept), kRejected (solved, but its verdict
/// failed or it disagrees with its neighbours), kEmpty (too few points, or the solve refused),
/// the last two filled from their neighbours.
enum class CellStatus { kSolved, kRejected, kEmpty };
const char* CellStatusName(CellStatus status);

/// The blended transform field: cell transforms (unified frame, metres, from the source as
/// delivered) at the cells' centres, weighted bilinearly by where the globally registered point
/// falls (clamped beyond the outer centres), so it is continuous across cell borders.
class CellField {
 public:
  CellField() = default;
  /// One transform everywhere (the whole-block answer).
  explicit CellField(const Eigen::Matrix4d& rigid) : global_(rigid) {}
  CellField(CellGrid grid, Eigen::Matrix4d global, std::vector<Eigen::Matrix4d> cells);
  /// The warped point (unified frame, metres).
  Eigen::Vector3d Apply(const Eigen::Vector3d& p) const;
  /// The blended transform at a point; Apply(p) is Blend(p) * p.
  Eigen::Matrix4d Blend(const Eigen::Vector3d& p) const;
  /// Warps every point of a cloud already in the unified frame.
  void ApplyInPlace(cloud::PointCloud& cloud) const;
  const CellGrid& grid() const { return grid_; }

 private:
  CellGrid grid_;
  Eigen::Matrix4d global_ = Eigen::Matrix4d::Identity();
  std::vector<Eigen::Matrix4d> cells_;  // row-major, iy * nx + ix
};

/// One cell of the report.
struct CellResult {
  int ix = 0, iy = 0;
  CellStatus status = CellStatus::kEmpty;
  std::string reason;                                ///< Why it was rejected or left empty.
  std::size_t source_points = 0, target_points = 0;  ///< With the margin.
  /// Where the field sits: the solved transform (kSolved) or the neighbours' mean (otherwise),
  /// files' coordinates like RegisterResult::transform.
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  /// The cell's own solve (kSolved and kRejected cells: those whose solve ran).
  Eigen::Matrix4d solved = Eigen::Matrix4d::Identity();
  Verdict verdict = Verdict::kFailed;
  double rmse = 0;  ///< The cell solve's NN-RMSE after registration.
  /// Median over solved neighbours of how far the two transforms put the shared border apart.
  double disagreement_m = 0;
  double ms = 0;
};

struct PiecewiseSettings {
  double cell_m = 200;
  double margin_fraction = 0.25;  ///< Margin on each side, as a share of the cell edge.
  /// A solved cell whose median disagreement exceeds the larger of this and the factor times
  /// the median of all cells' is rejected (worst first).
  double max_disagreement_m = 0.3;
  double disagreement_factor = 4;
  /// Cells with fewer points than this on a side are left empty.
  std::size_t min_cell_points = 2000;
  /// > 0: the whole-block solve runs on voxel samples of this size (it only seeds the cells).
  double global_voxel_m = 1.0;
  RegisterSettings global;  ///< The whole-block solve.
  RegisterSettings cell;    ///< Each cell's: from the global pose, coarse search off.
  /// Defaults: the global chain as given, cells without a coarse search and with gates from 2 m.
  static PiecewiseSettings From(const RegisterSettings& chain, double cell_m);
};

/// The whole piecewise registration.
struct PiecewiseResult {
  RegisterResult global;  ///< The whole-block solve (its transform is the rigid answer).
  CellGrid grid;
  std::vector<CellResult> cells;  ///< Row-major, iy * nx + ix.
  CellField field;
  preprocess::UnitScale units;  ///< Of the target's CRS: the field works in metres.
  int solved = 0, rejected = 0, empty = 0;
  double ms = 0;
  std::vector<std::pair<std::string, double>> stage_ms;
};

/// A cell's own solve, as the local run or a remote replica delivers it.
struct CellSolve {
  bool ran = false;  ///< False: too few points or the solve refused (`reason`).
  std::string reason;
  RegisterResult result;  ///< Transform from the globally moved cell source (metres).
  std::size_t source_points = 0, target_points = 0;
  double height = 0;  ///< Mean z of the cell's target points: where borders are compared.
  double ms = 0;
};

/// Judges the cells against their neighbours, fills the rest, and builds the field.
/// `global` maps the unified source into the target (metres).
void CombineCells(const CellGrid& grid, const Eigen::Matrix4d& global,
                  const std::vector<CellSolve>& solves, const PiecewiseSettings& settings,
                  PiecewiseResult* result);

/// The cells' point sets: for each cell (row-major) the indices of `cloud` inside it with its
/// margin.
std::vector<std::vector<std::size_t>> CellMembers(const cloud::PointCloud& cloud,
                                                  const CellGrid& grid);

/// Both sides in one frame, the target's CRS in metres (as the chain unifies them), snapped to
/// 1/1024 m: the wire carries such coordinates exactly, so replicas solve what a local run does.
struct UnifiedPair {
  cloud::PointCloud source, target;
  preprocess::UnitScale units;  ///< Of the target's CRS.
};
UnifiedPair UnifyPair(const cloud::PointCloud& source, const cloud::PointCloud& target,
                      const RegisterSettings& settings);

/// The chain settings for clouds already unified (no overrides, no CRS needed).
RegisterSettings ForUnified(const RegisterSettings& settings);

/// The whole-block solve's settings for a unified pair: ForUnified(s.global), and for a
/// similarity of a surface-model source its heights matched although the voxel samples are
/// too thin for the automatic choice (the block's scale comes from them; the cells are rigid).
RegisterSettings WholeBlockSettings(const UnifiedPair& pair, const PiecewiseSettings& s);

/// The whole-block solve's clouds: voxel samples (global_voxel_m; > 0) or the pair itself.
std::pair<cloud::PointCloud, cloud::PointCloud> GlobalClouds(const UnifiedPair& pair,
                                                             const PiecewiseSettings& settings);

/// The cells of a block: the grid over the source moved by the whole-block pose (metres) and
/// each cell's members; local runs and replicas solve the same clouds (CellClouds).
struct CellPlan {
  CellGrid grid;
  cloud::PointCloud moved;  ///< The unified source moved by the whole-block pose.
  std::vector<std::vector<std::size_t>> source_members, target_members;
};
CellPlan PlanCellsOf(const UnifiedPair& pair, const Eigen::Matrix4d& global,
                     const PiecewiseSettings& settings);

/// Cell k's clouds; false (and `solve` says why) when a side has fewer than min_cell_points.
/// Fills the solve's point counts and height.
bool CellClouds(const CellPlan& plan, const UnifiedPair& pair, std::size_t k,
                const PiecewiseSettings& settings, cloud::PointCloud* source,
                cloud::PointCloud* target, CellSolve* solve);

/// Combines the cells (CombineCells) and expresses the transforms in the files' units; without
/// a plan (the whole block was not solved) only the whole-block result is kept.
PiecewiseResult FinishPiecewise(RegisterResult global, const CellPlan* plan,
                                const std::vector<CellSolve>& solves,
                                const PiecewiseSettings& settings,
                                const preprocess::UnitScale& units);

/// Runs the whole-block solve, every cell's, and combines them.
PiecewiseResult RegisterPiecewise(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                  const PiecewiseSettings& settings,
                                  const solve::LearnedSolver* learned = nullptr);

/// The source warped by the field into the target's CRS (reprojected first when the CRSs
/// differ), with its attributes.
cloud::PointCloud WarpSource(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             const PiecewiseResult& result, const RegisterSettings& settings);

/// Median |DSM difference| (1 m cells, shared cells only; b's by the highest point, a's as
/// `a_cells` says) of two clouds in one frame, over all and per grid cell (row-major; NaN where
/// a cell shares none).
struct DsmSummary {
  double median_abs_m = 0;
  std::vector<double> cell_median_abs_m;
  eval::DsmCells a_cells = eval::DsmCells::kHighest;
};
/// `a` and `b` in the files' coordinates of `units` (the grid is in metres).
DsmSummary SummariseDsm(const cloud::PointCloud& a, const cloud::PointCloud& b,
                        const CellGrid& grid, const preprocess::UnitScale& units,
                        double raster_m = 1.0, eval::DsmCells a_cells = eval::DsmCells::kHighest);

/// The rigid counterpart of a piecewise result: its whole-block transform as the field.
PiecewiseResult RigidOf(const PiecewiseResult& result);

}  // namespace lprnet::pipeline
