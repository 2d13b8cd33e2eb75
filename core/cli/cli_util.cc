#include "cli_util.h"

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
  return pipeline::ComputeMetrics(io::ReadCloud(o.source), io::ReadCloud(o.target), o);
}

}  // namespace lprnet::cli
