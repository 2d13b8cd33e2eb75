// The benchmark harness behind `lprnet bench`: named methods on paper-protocol and
// heterogeneous pairs built from real LiDAR, or on the real cross-source pair; results as
// JSON (stable schema), Markdown and a PNG bar chart.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lprnet/model/model.h"
#include "lprnet/pipeline/register.h"

namespace lprnet::pipeline {

/// What to run.
struct BenchOptions {
  std::string protocol = "paper";  ///< paper | hetero | cross | scene (generated scenes)
  std::vector<std::string> methods = {"default", "paper", "icp"};
  int pairs = 20;        ///< paper / hetero pairs (cross has one)
  uint64_t seed = 1000;  ///< First pair's seed.
  std::string data_dir = "tests/data";
  std::string models_root;                    ///< Holds fmr/1 and pointnetlk/1 (for those methods).
  double scene_size_m = 100;                  ///< Edge of the generated scenes (protocol scene).
  const std::atomic<bool>* cancel = nullptr;  ///< Passed to every registration.
  std::function<void(int done, int total)> progress;
};

/// Methods `RunBench` knows: "default" (the default chain), "paper" (the paper's: learned
/// solve + ICP), "lprnet-alone" (the learned solve without ICP), "fmr" / "pointnetlk" (the
/// paper's chain with the shared-MLP models of that name) and the baselines.
const std::vector<std::string>& BenchMethods();
/// Register settings of a named method; throws std::invalid_argument for an unknown one.
RegisterSettings MethodSettings(const std::string& method);

/// A 60 m tile of a real cloud (metres) with at least min_points points, placed by the seed;
/// the tiles the simulated pairs are made from.
cloud::PointCloud BenchTile(const cloud::PointCloud& cloud, uint64_t seed, std::size_t min_points);

/// Runs the benchmark. JSON: {protocol, pairs, seed, methods: [{method, pairs, strict, loose,
/// median_rre_deg, median_rte_m, rmse_t, median_ms}] | cross: [{method, within_1m, nn_rmse,
/// dsm_diff, ms, regions: [{region, nn_rmse, dsm_diff}]}], runs: [...]}.
nlohmann::json RunBench(const BenchOptions& options, const model::Model& model);
/// The tables of a result in Markdown.
std::string BenchMarkdown(const nlohmann::json& result);
/// A bar chart of strict success (or, for cross, the share within 1 m) per method.
void WriteBenchChart(const nlohmann::json& result, const std::string& png_path);

}  // namespace lprnet::pipeline
