// The metrics of a pair (NN-RMSE, DSM difference and, with a ground truth, RRE / RTE / RMSE-T),
// and the one place where results become JSON (the CLI's and the service's report_json).
#pragma once

#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/piecewise.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/unify.h"

namespace lprnet::pipeline {

/// What to score a source / target pair with.
struct MetricsSettings {
  std::optional<Eigen::Matrix4d> transform;  ///< Source-to-target, file coordinates.
  std::optional<Eigen::Matrix4d> gt;         ///< True source-to-target transform.
  std::string dsm_png;                       ///< Non-empty: write the before | after heat map.
  double cell = 1.0;                         ///< DSM cell (m).
  double cap = 1.0;                          ///< NN distances above this leave nn_rmse_capped.
  preprocess::UnifySettings unify;
};

/// NN-RMSE and DSM difference of one pose of the pair.
struct PoseMetrics {
  double nn_rmse = 0;         ///< Over every source point, metres.
  double nn_rmse_capped = 0;  ///< Over the source points within `cap` of the target.
  double cap_m = 0;
  double inlier_fraction = 0;  ///< Share of the source within the cap.
  double dsm_diff = 0;         ///< Mean absolute max-z difference; NaN without a common cell.
  double dsm_cell_m = 0;
  std::size_t dsm_common_cells = 0;
};

/// Errors against a ground truth (about the source centroid).
struct TruthErrors {
  double rre_deg = 0, rte_m = 0, rmse_t = 0;
  bool strict = false, loose = false;
};

/// What ComputeMetrics measured.
struct PairMetrics {
  PoseMetrics before;
  std::optional<PoseMetrics> after;  ///< With a transform.
  std::optional<Eigen::Matrix4d> transform;
  std::optional<TruthErrors> gt;  ///< With a ground truth.
  std::string dsm_png;            ///< The heat map written, if asked.
};

/// Scores the pair as delivered and (with a transform) registered, and against a ground truth.
PairMetrics ComputeMetrics(const cloud::PointCloud& source, const cloud::PointCloud& target,
                           const MetricsSettings& settings);

/// The `lprnet metrics --json` object: "before" (and "after") blocks, "gt" with a ground truth.
nlohmann::json MetricsJson(const PairMetrics& metrics);

/// The JSON of a registration (the `lprnet register --json` contract).
nlohmann::json RegisterJson(const RegisterResult& result);

/// The "piecewise" object of `lprnet register --piecewise --json`: the grid, every cell's
/// status and transform, and (when given) the DSM figures of the rigid and the warped source.
nlohmann::json PiecewiseJson(const PiecewiseResult& result, const DsmSummary* rigid = nullptr,
                             const DsmSummary* warped = nullptr);

/// PiecewiseJson with the DSM figures measured: the source warped by the field (into
/// `warped`, when the whole block was solved) and moved rigidly, each against the target.
nlohmann::json PiecewiseReport(const cloud::PointCloud& source, const cloud::PointCloud& target,
                               const PiecewiseResult& result, const RegisterSettings& settings,
                               std::optional<cloud::PointCloud>* warped);

/// One line of a "piecewise" object for people: "N cells (s solved, r rejected, e empty);
/// median |DSM difference| rigid X -> piecewise Y, worst cell A -> B".
std::string PiecewiseSummary(const nlohmann::json& piecewise);

/// The JSON of a benchmark (the `lprnet bench` bench.json contract).
nlohmann::json BenchJson(const BenchResult& result);

/// The `lprnet info --json` object of a file.
nlohmann::json SummaryJson(const io::CloudSummary& summary);

/// A 4x4 matrix as a nested row-major JSON array.
nlohmann::json MatrixJson(const Eigen::Matrix4d& m);

}  // namespace lprnet::pipeline
