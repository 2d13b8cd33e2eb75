// Shared pieces of the CLI commands (internal to the lprnet tool).
#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/pipeline/report.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/scene.h"

namespace lprnet::cli {

/// Parses and runs the app; errors end as one line `lprnet: error: <reason>` and exit code 1.
int RunApp(CLI::App& app, int argc, char** argv);

/// Thrown by a command that has printed its result but must exit with `code` (register: 3
/// when the verdict is failed).
struct ExitStatus {
  int code;
};

/// The verdict and its reasons as the lines the CLI prints.
std::string VerdictLines(const pipeline::Quality& quality);
/// "0.123 m", or "n/a" for a figure with nothing to measure (NaN).
std::string Metres(double value);

/// Wall time since construction.
class Stopwatch {
 public:
  double Ms() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
        .count();
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

/// Writes lidar.las, photo.las and gt.txt of a scene into dir.
void WriteScene(const sim::Scene& scene, const std::string& dir);

/// Inputs of `lprnet metrics`: two files and what to score them with.
struct MetricsOptions : pipeline::MetricsSettings {
  std::string source, target;
};

/// pipeline::ComputeMetrics on two files.
nlohmann::json ComputeMetrics(const MetricsOptions& options);

/// The embedded model's directory ($LPRNET_DEFAULT_MODEL overrides the built-in path).
std::string DefaultModelDir();
/// The folder holding the shipped models (default/, fmr/, pointnetlk/).
std::string VariantModelsRoot();

using pipeline::MatrixJson;
using pipeline::RegisterJson;

}  // namespace lprnet::cli
