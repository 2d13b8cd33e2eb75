#include "cli_util.h"

#include <cstdlib>
#include <filesystem>

#include "lprnet/io/formats.h"
#include "lprnet/sim/pairs.h"

namespace lprnet::cli {

using nlohmann::json;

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
