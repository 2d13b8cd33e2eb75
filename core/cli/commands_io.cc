#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"

namespace lprnet::cli {
namespace {

using nlohmann::json;

void PrintSummary(const std::string& path, const io::CloudSummary& s) {
  std::printf("%s\n  format   %s\n  points   %llu\n", path.c_str(), io::FormatName(s.format),
              static_cast<unsigned long long>(s.points));
  if (!s.bounds.Empty()) {
    std::printf("  min      %.3f %.3f %.3f\n  max      %.3f %.3f %.3f\n", s.bounds.min.x(),
                s.bounds.min.y(), s.bounds.min.z(), s.bounds.max.x(), s.bounds.max.y(),
                s.bounds.max.z());
  }
  const std::string crs = s.crs.Describe();
  std::printf("  crs      %s\n", crs.empty() ? "(unknown)" : crs.substr(0, 100).c_str());
  if (!s.crs.Empty()) std::printf("  units    %g m per unit\n", s.crs.linear_unit_m);
  std::string attrs;
  for (const auto& a : s.attributes) attrs += (attrs.empty() ? "" : ", ") + a;
  std::printf("  fields   %s\n", attrs.empty() ? "(none)" : attrs.c_str());
  if (s.las) {
    std::printf("  las      %d.%d, point format %d, %d-byte records\n", s.las->header.version_major,
                s.las->header.version_minor, s.las->header.point_format,
                s.las->header.record_length);
  }
}

std::array<double, 4> ParseCrop(const std::string& text) {
  std::array<double, 4> r{};
  std::istringstream in(text);
  char comma = 0;
  if (!(in >> r[0] >> comma >> r[1] >> comma >> r[2] >> comma >> r[3]) || !in.eof()) {
    throw io::IoError("--crop expects xmin,ymin,xmax,ymax, got '" + text + "'");
  }
  return r;
}

}  // namespace

void AddIoCommands(CLI::App& app) {
  {
    auto* cmd = app.add_subcommand("info", "Print format, point count, bounds and CRS of a file");
    auto path = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    cmd->add_option("FILE", *path, "Point cloud (las, laz, ply, pcd, xyz/txt/csv, tif)")
        ->required();
    cmd->add_flag("--json", *as_json, "Print one JSON object");
    cmd->callback([path, as_json] {
      const io::CloudSummary s = io::SummarizeCloud(*path);
      if (*as_json) {
        std::cout << pipeline::SummaryJson(s).dump() << "\n";
      } else {
        PrintSummary(*path, s);
      }
    });
  }
  {
    auto* cmd = app.add_subcommand("convert", "Convert between formats (chosen by extension)");
    auto in = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    auto every = std::make_shared<std::size_t>(1);
    auto crop = std::make_shared<std::string>();
    cmd->add_option("IN", *in, "Input file")->required();
    auto scale = std::make_shared<double>(0);
    cmd->add_option("OUT", *out, "Output file (.las .laz .ply .pcd .xyz)")->required();
    cmd->add_option("--every", *every, "Keep every N-th point")->check(CLI::PositiveNumber);
    cmd->add_option("--crop", *crop, "Keep xmin,ymin,xmax,ymax (file coordinates)");
    cmd->add_option("--scale", *scale,
                    "LAS/LAZ output: units per integer step (default: the input's scale, "
                    "else 0.001)")
        ->check(CLI::PositiveNumber);
    cmd->callback([=] {
      io::ReadOptions options;
      options.every = *every;
      if (!crop->empty()) options.crop = ParseCrop(*crop);
      io::FormatFromPath(*out);  // reject an unknown output type before reading
      io::LasMetadata meta;
      const cloud::PointCloud c = io::ReadCloud(*in, options, &meta);
      const bool from_las = io::IsLasFamily(io::FormatFromPath(*in));
      io::WriteOptions wo;
      if (*scale > 0) wo.scale = std::array<double, 3>{*scale, *scale, *scale};
      io::WriteCloud(*out, c, from_las ? &meta : nullptr, wo);
      std::fprintf(stderr, "wrote %zu points to %s\n", c.size(), out->c_str());
    });
  }
  {
    auto* cmd = app.add_subcommand(
        "demo",
        "Generate the built-in sample scene (LiDAR + misaligned photogrammetry) and "
        "report its misalignment and metrics");
    auto dir = std::make_shared<std::string>();
    auto seed = std::make_shared<uint64_t>(1);
    auto as_json = std::make_shared<bool>(false);
    cmd->add_option("--out", *dir, "Folder for lidar.las, photo.las, gt.txt (default: temporary)");
    cmd->add_option("--seed", *seed, "Scene seed")->capture_default_str();
    cmd->add_flag("--json", *as_json, "Print one JSON object");
    cmd->callback([dir, seed, as_json] {
      namespace fs = std::filesystem;
      const bool temporary = dir->empty();
      const fs::path folder =
          temporary ? fs::temp_directory_path() / ("lprnet-demo-" + std::to_string(::getpid()))
                    : fs::path(*dir);
      fs::create_directories(folder);
      sim::SceneSettings settings;
      settings.seed = *seed;
      const Stopwatch clock;
      const sim::Scene scene = sim::MakeScene(settings);
      WriteScene(scene, folder.string());
      // Register the pair with the default chain, then score the result against the truth.
      const cloud::PointCloud photo = io::ReadCloud((folder / "photo.las").string());
      const cloud::PointCloud lidar = io::ReadCloud((folder / "lidar.las").string());
      const pipeline::RegisterSettings defaults;
      const pipeline::RegisterResult reg = pipeline::Register(photo, lidar, defaults);
      pipeline::MetricsSettings o;
      o.transform = reg.transform;
      o.gt = scene.gt;
      json j = pipeline::MetricsJson(pipeline::ComputeMetrics(photo, lidar, o));
      const Eigen::Matrix4d identity = Eigen::Matrix4d::Identity();
      const Eigen::Vector3d pivot = cloud::Centroid(photo);
      j["misalignment"] = {{"rotation_deg", eval::RotationErrorDeg(identity, scene.gt)},
                           {"translation_m", eval::TranslationErrorM(identity, scene.gt, pivot)}};
      j["register"] = RegisterJson(reg);
      j["lidar"] = pipeline::SummaryJson(io::SummarizeCloud((folder / "lidar.las").string()));
      j["photo_points"] = scene.photo.size();
      j["ms"] = clock.Ms();
      j["folder"] = temporary ? "" : folder.string();
      if (temporary) fs::remove_all(folder);
      if (*as_json) {
        std::cout << j.dump() << "\n";
        return;
      }
      std::printf("sample scene (seed %llu): %zu LiDAR points, %zu photogrammetry points, %s\n",
                  static_cast<unsigned long long>(*seed), scene.lidar.size(), scene.photo.size(),
                  scene.lidar.crs.Describe().c_str());
      std::printf("misalignment as delivered: %.2f deg, %.2f m (at the photo centroid)\n",
                  j["misalignment"]["rotation_deg"].get<double>(),
                  j["misalignment"]["translation_m"].get<double>());
      std::printf("registered photo->LiDAR transform (%.0f ms, %s):\n", reg.ms,
                  reg.converged ? "converged" : "not converged");
      for (int r = 0; r < 4; ++r) {
        const auto& t = reg.transform;
        std::printf("  %12.8f %12.8f %12.8f %16.4f\n", t(r, 0), t(r, 1), t(r, 2), t(r, 3));
      }
      std::printf("error against the truth: %.3f deg, %.3f m (strict 1 deg / 0.1 m: %s)\n",
                  j["gt"]["rre_deg"].get<double>(), j["gt"]["rte_m"].get<double>(),
                  j["gt"]["strict"].get<bool>() ? "yes" : "no");
      std::printf("                     before     after\n");
      for (const char* key : {"nn_rmse", "nn_rmse_capped", "dsm_diff"}) {
        std::printf("  %-16s %9.3f m   %9.3f m\n", key, j["before"][key].get<double>(),
                    j["after"][key].get<double>());
      }
    });
  }
}

}  // namespace lprnet::cli
