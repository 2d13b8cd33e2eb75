// The benchmark harness behind `lprnet bench`: named methods on paper-protocol and
// heterogeneous pairs built from real LiDAR, or on the real cross-source pair; results as
// JSON (stable schema), Markdown and a PNG bar chart.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "lprnet/pipeline/register.h"
#include "lprnet/solve/learned.h"

namespace lprnet::pipeline {

/// What to run.
struct BenchOptions {
  std::string protocol = "paper";  ///< paper | hetero | surface | cross | scene | quality
  std::vector<std::string> methods = {"default", "paper", "icp"};
  int pairs = 20;                       ///< paper / hetero / scene pairs (cross has one)
  uint64_t seed = 1000;                 ///< First pair's seed.
  std::string data_dir = "tests/data";  ///< Holds lidar/ and cross_source/ (not for scene).
  double scene_size_m = 100;            ///< Edge of the generated scenes (protocol scene).
  /// cross: the pair's files or folders a side, each side read as one cloud (as `register`
  /// reads them); empty: the shipped pair (data_dir/cross_source).
  std::vector<std::string> cross_source, cross_target;
  /// paper / hetero / surface: the files the pairs' tiles are cut from, in turn (e.g. the
  /// user's own, before and after a fine-tune on them); empty: the three shipped clouds.
  std::vector<std::string> clouds;
  /// paper / hetero / surface: the misalignment's range (the protocols' 30 deg / 2 m); smaller
  /// ranges measure a solver's basin.
  double max_rotation_deg = 30, max_translation_m = 2;
  double max_scale_ppm = 0;  ///< Scale error of the source (ppm; not for cross).
  /// paper / hetero / surface / scene: each pair also written here as pair_NNN/source.las,
  /// target.las and gt.txt (lprnet simulate's layout), so `lprnet register` reproduces a run.
  std::string pairs_out;
  /// Applied to every method's settings: kSimilarity lets the chains solve the scale.
  TransformKind transform = TransformKind::kRigid;
  /// false: learned methods solve on the non-ground points, as the paper does.
  bool learned_with_ground = true;
  /// The learned solver of a learned method (kLprnet: the default model; kFmr, kPointNetLk:
  /// the shared-MLP models of that name); asked once per method that needs one.
  std::function<std::shared_ptr<const solve::LearnedSolver>(Method)> solver;
  const std::atomic<bool>* cancel = nullptr;  ///< Passed to every registration.
  std::function<void(int done, int total)> progress;
};

/// One registration of the benchmark.
struct BenchRun {
  int pair = 0;
  uint64_t seed = 0;
  std::string method;
  double rre_deg = 0, rte_m = 0, ms = 0;
  double solve_ms = 0;  ///< The learned solve's stage alone (0: the method has none).
  int tiles = 0;        ///< Tiles the learned solve solved.
  std::string verdict;  ///< The registration's quality verdict ("" for `start` and errors).
  /// The translation error at the source's centroid split into its horizontal and vertical
  /// parts (where a registration goes wrong: sliding on a surface or sitting above it).
  double rte_horizontal_m = 0, rte_vertical_m = 0;
  double scale_error_ppm = 0;  ///< |scale of the estimate - scale of the truth| in ppm.
  /// The scales themselves, (s - 1) in ppm: whether an error is a shortfall or an overshoot.
  double scale_ppm = 0, true_scale_ppm = 0;
  std::string error;  ///< Non-empty: it failed and counts as the identity.
};

/// A method's summary over the pairs.
struct BenchRow {
  std::string method;
  int pairs = 0;
  double strict = 0;  ///< Share within 1 deg / 0.1 m.
  double loose = 0;   ///< Share within 5 deg / 0.3 m.
  double median_rre_deg = 0, median_rte_m = 0, rmse_t = 0;
  double median_ms = 0;  ///< Median wall time of one registration.
  double median_scale_error_ppm = 0;
};

/// The cross-source pair, per method (the shape of the paper's Tables III / IV); NaN where a
/// region holds no points.
struct CrossRow {
  struct Region {
    std::string region;  ///< SW, SE, NW, NE quadrant of the LiDAR's box.
    double nn_rmse = 0, dsm_diff = 0;
  };
  std::string method;
  double within_1m = 0, nn_rmse = 0, dsm_diff = 0, ms = 0;
  std::vector<Region> regions;
  std::string error;
};

/// The outcome: `methods` and `runs` for the simulated protocols, `cross` for the real pair.
struct BenchResult {
  std::string protocol;
  int pairs = 0;
  uint64_t seed = 0;
  double max_rotation_deg = 0, max_translation_m = 0;  ///< The misalignment's range (paper etc.).
  double max_scale_ppm = 0;
  std::vector<BenchRow> methods;
  std::vector<CrossRow> cross;
  std::vector<std::string> cross_source, cross_target;  ///< cross: the files read a side.
  std::vector<std::string> clouds;  ///< paper / hetero / surface: the files the tiles came from.
  std::vector<BenchRun> runs;
};

/// Methods `RunBench` knows: "default" (the default chain), "default+learned" (the learned stage
/// added to it), "paper" (the paper's chain: learned solve + ICP), "lprnet-alone" (the learned
/// solve without ICP), "our-icp" (the chain's ICP alone, from the delivered pose), "fmr" /
/// "pointnetlk" (the paper's chain with the shared-MLP models of that name) and the baselines.
const std::vector<std::string>& BenchMethods();
/// Register settings of a named method; throws std::invalid_argument for an unknown one.
RegisterSettings MethodSettings(const std::string& method);

/// A 60 m tile of a real cloud (metres) with at least min_points points, placed by the seed;
/// the tiles the simulated pairs are made from.
cloud::PointCloud BenchTile(const cloud::PointCloud& cloud, uint64_t seed, std::size_t min_points);

/// One registration of the quality benchmark (the default chain).
struct QualityRun {
  std::string kind;  ///< "paper" | "hetero" | "surface" (positives) or a NegativeKinds() name.
  int pair = 0;
  uint64_t seed = 0;
  bool negative = false;
  bool held_out = false;  ///< Odd pairs are reported; even pairs choose the thresholds.
  Quality quality;        ///< Figures measured; its verdict is that of the shipped settings.
  double rre_deg = 0, rte_m = 0;
  bool strict = false, loose = false;  ///< Positives only.
  std::string error;                   ///< The registration threw: no answer (failed).
  double ms = 0;
};

/// Positive pairs (paper, hetero and surface protocols) and negative ones (every
/// sim::NegativeKinds() kind), `pairs` of each; thresholds chosen on the even pairs, confusion of
/// the odd ones.
struct QualityBenchResult {
  int pairs = 0;
  uint64_t seed = 0;
  QualitySettings shipped;     ///< RegisterSettings' defaults, which the runs' verdicts use.
  QualitySettings calibrated;  ///< Chosen on the calibration half.
  std::vector<QualityRun> runs;
};

/// What a run counts as in the confusion table: "strict", "loose only", "missed" (positives by
/// their errors) or "negative: <kind>".
std::string QualityClass(const QualityRun& run);
/// The verdict of a run's figures under other settings.
Verdict Rejudge(const QualityRun& run, const QualitySettings& settings);
/// Thresholds that give no negative pair and at most 1 % of the pairs that missed the loose
/// threshold a good verdict while keeping the most strict successes good (each bound then
/// centred in the range that does as well).
QualitySettings CalibrateQuality(const std::vector<QualityRun>& runs, const QualitySettings& base);

QualityBenchResult RunQualityBench(const BenchOptions& options);
nlohmann::json QualityBenchJson(const QualityBenchResult& result);
/// The held-out confusion tables (calibrated and shipped thresholds) and the thresholds.
std::string QualityMarkdown(const QualityBenchResult& result);

/// The real clouds the simulated pairs come from (metres, CRS dropped: pairs share one frame):
/// the three shipped ones under data_dir.
std::vector<cloud::PointCloud> BenchClouds(const std::string& data_dir);
/// The same for the named files.
std::vector<cloud::PointCloud> BenchClouds(const std::vector<std::string>& files);
/// The shipped clouds' files under data_dir.
std::vector<std::string> BenchCloudFiles(const std::string& data_dir);

/// Runs the benchmark; a failed registration is a run with its error, never a skip.
BenchResult RunBench(const BenchOptions& options);
/// The tables of a result in Markdown.
std::string BenchMarkdown(const BenchResult& result);
/// A bar chart of strict success (or, for cross, the share within 1 m) per method.
void WriteBenchChart(const BenchResult& result, const std::string& png_path);

}  // namespace lprnet::pipeline
