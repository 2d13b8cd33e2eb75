#include "cli_util.h"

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
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lprnet: error: %s\n", e.what());
    return 1;
  }
  return 0;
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
