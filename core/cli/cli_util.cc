#include "cli_util.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "lprnet/io/formats.h"
#include "lprnet/sim/pairs.h"

namespace lprnet::cli {

using nlohmann::json;

int RunApp(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const ExitStatus& e) {
    return e.code;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lprnet: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

std::string Metres(double v) {
  if (!std::isfinite(v)) return "n/a";
  char text[32];
  std::snprintf(text, sizeof text, "%.3f m", v);
  return text;
}

std::string VerdictLines(const pipeline::Quality& q) {
  std::string out = std::string("verdict: ") + pipeline::VerdictName(q.verdict);
  if (q.solved) {
    char figures[256];
    std::snprintf(figures, sizeof figures,
                  " (within %.2f m: %.0f %% -> %.0f %%, inlier RMSE %s, overlap %.0f %%, "
                  "constraint %.3g, peak %.3f)",
                  q.inlier_distance_m, 100 * q.inliers_before, 100 * q.inliers_after,
                  Metres(q.inlier_rmse_m).c_str(), 100 * q.overlap, q.constraint, q.peak);
    out += figures;
  }
  out += "\n";
  for (const auto& why : q.reasons) out += "  - " + why + "\n";
  return out;
}

void WriteScene(const sim::Scene& scene, const std::string& dir) {
  namespace fs = std::filesystem;
  io::WriteCloud((fs::path(dir) / "lidar.las").string(), scene.lidar);
  io::WriteCloud((fs::path(dir) / "photo.las").string(), scene.photo);
  sim::WriteTransform((fs::path(dir) / "gt.txt").string(), scene.gt);
}

json ComputeMetrics(const MetricsOptions& o) {
  return pipeline::MetricsJson(
      pipeline::ComputeMetrics(io::ReadCloud(o.source), io::ReadCloud(o.target), o));
}

std::string DefaultModelDir() {
  if (const char* env = std::getenv("LPRNET_DEFAULT_MODEL"); env && *env) return env;
  return LPRNET_DEFAULT_MODEL;
}

std::string VariantModelsRoot() {
  return (std::filesystem::path(DefaultModelDir()) / ".." / "..").lexically_normal().string();
}

}  // namespace lprnet::cli
