// JSON reports shared by the CLI and the service: the `register --json` object and the metrics
// of a pair (NN-RMSE, DSM difference and, with a ground truth, RRE / RTE / RMSE-T).
#pragma once

#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "lprnet/cloud/point_cloud.h"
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

/// "before" (and "after" with a transform) blocks of NN-RMSE / DSM difference, and a "gt" block
/// with RRE, RTE, RMSE-T and success when a ground truth is given.
nlohmann::json ComputeMetrics(const cloud::PointCloud& source, const cloud::PointCloud& target,
                              const MetricsSettings& settings);

/// The JSON of a registration (the `lprnet register --json` contract).
nlohmann::json RegisterJson(const RegisterResult& result);

/// A 4x4 matrix as a nested row-major JSON array.
nlohmann::json MatrixJson(const Eigen::Matrix4d& m);

}  // namespace lprnet::pipeline
