// filter-ground, simulate, scene and metrics.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/preprocess/csf.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/sim/scene.h"

namespace lprnet::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string OutputExtension(const std::string& input) {
  const io::Format f = io::FormatFromPath(input);
  return (f == io::Format::kPly || f == io::Format::kPcd || f == io::Format::kXyz)
             ? fs::path(input).extension().string()
             : std::string(".las");
}

void AddFilterGround(CLI::App& app) {
  auto* cmd = app.add_subcommand("filter-ground",
                                 "Label ground with the Cloth Simulation Filter "
                                 "(class 2 ground, 1 elsewhere)");
  auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
  auto s = std::make_shared<preprocess::CsfSettings>();
  auto no_smooth = std::make_shared<bool>(false);
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("IN", *in, "Input cloud")->required();
  cmd->add_option("OUT", *out, "Output cloud")->required();
  cmd->add_option("--cloth-resolution", s->cloth_resolution, "Particle spacing (m)")
      ->capture_default_str();
  cmd->add_option("--rigidness", s->rigidness, "1 soft .. 3 hard")
      ->capture_default_str()
      ->check(CLI::Range(1, 3));
  cmd->add_option("--time-step", s->time_step, "Simulation time step")->capture_default_str();
  cmd->add_option("--class-threshold", s->class_threshold, "Ground distance to the cloth (m)")
      ->capture_default_str();
  cmd->add_option("--iterations", s->iterations, "Maximum iterations")->capture_default_str();
  cmd->add_option("--height-threshold", s->height_threshold, "Slope smoothing step (m)")
      ->capture_default_str();
  cmd->add_flag("--no-slope-smoothing", *no_smooth, "Skip the steep-slope post-processing");
  cmd->add_flag("--json", *as_json, "Print one JSON object");
  cmd->callback([=] {
    s->slope_smoothing = !*no_smooth;
    io::LasMetadata meta;
    cloud::PointCloud c = io::ReadCloud(*in, {}, &meta);
    const Stopwatch clock;
    const preprocess::CsfResult r = preprocess::ClothSimulationFilter(c, *s);
    const double ms = clock.Ms();
    c.classification.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) c.classification[i] = r.ground[i] ? 2 : 1;
    io::WriteCloud(*out, c, io::IsLasFamily(io::FormatFromPath(*in)) ? &meta : nullptr);
    const json j = {{"points", c.size()},
                    {"ground", r.ground_count},
                    {"iterations", r.iterations},
                    {"particles", r.particles},
                    {"ms", ms},
                    {"out", *out}};
    if (*as_json) {
      std::cout << j.dump() << "\n";
    } else {
      std::fprintf(stderr, "%zu of %zu points are ground (%d iterations, %zu particles, %.0f ms)\n",
                   r.ground_count, c.size(), r.iterations, r.particles, ms);
    }
  });
}

void AddSimulate(CLI::App& app) {
  auto* cmd = app.add_subcommand("simulate",
                                 "Make a misaligned pair from a real cloud "
                                 "(paper or heterogeneous protocol)");
  auto protocol = std::make_shared<std::string>("paper");
  auto seed = std::make_shared<uint64_t>(1);
  auto in = std::make_shared<std::string>(), dir = std::make_shared<std::string>();
  auto range = std::make_shared<sim::Misalignment>();
  cmd->add_option("--protocol", *protocol, "paper | hetero")
      ->capture_default_str()
      ->check(CLI::IsMember({"paper", "hetero"}));
  cmd->add_option("--seed", *seed, "Random seed")->capture_default_str();
  cmd->add_option("--max-rotation", range->max_rotation_deg, "Degrees")->capture_default_str();
  cmd->add_option("--max-translation", range->max_translation_m, "Metres")->capture_default_str();
  cmd->add_option("--scale-ppm", range->max_scale_ppm,
                  "Also scale the source by up to this many parts per million (either sign)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e5));
  cmd->add_option("IN", *in, "A real LiDAR cloud (the target)")->required();
  cmd->add_option("OUTDIR", *dir, "Folder for source.*, target.* and gt.txt")->required();
  cmd->callback([=] {
    cloud::PointCloud tile = io::ReadCloud(*in);
    const preprocess::UnitScale units = preprocess::ToMetres(tile);
    sim::SimulatedPair pair;
    if (*protocol == "paper") {
      sim::PaperProtocol p;
      p.misalignment = *range;
      pair = sim::SimulatePaper(tile, *seed, p);
    } else {
      sim::HeteroProtocol p;
      p.misalignment = *range;
      pair = sim::SimulateHetero(tile, *seed, p);
    }
    preprocess::FromMetres(pair.source, units);
    preprocess::FromMetres(pair.target, units);
    fs::create_directories(*dir);
    const std::string ext = OutputExtension(*in);
    io::WriteCloud((fs::path(*dir) / ("source" + ext)).string(), pair.source);
    io::WriteCloud((fs::path(*dir) / ("target" + ext)).string(), pair.target);
    sim::WriteTransform((fs::path(*dir) / "gt.txt").string(),
                        preprocess::TransformFromMetres(pair.gt, units));
    std::fprintf(stderr,
                 "%s pair: %zu source / %zu target points, %.1f%% removed, %.2f deg, %.2f m, "
                 "scale %+.0f ppm\n",
                 protocol->c_str(), pair.source.size(), pair.target.size(), 100 * pair.occlusion,
                 pair.rotation_deg, pair.translation_m, (pair.scale - 1) * 1e6);
  });
}

void AddScene(CLI::App& app) {
  auto* cmd = app.add_subcommand("scene", "Generate a LiDAR / photogrammetry sample scene");
  auto s = std::make_shared<sim::SceneSettings>();
  auto dir = std::make_shared<std::string>();
  cmd->add_option("--seed", s->seed, "Random seed")->capture_default_str();
  cmd->add_option("--size", s->size_m, "Square scene edge (m)")->capture_default_str();
  cmd->add_option("--buildings", s->buildings, "Number of buildings")->capture_default_str();
  cmd->add_option("--trees", s->trees, "Number of trees")->capture_default_str();
  cmd->add_option("--density", s->lidar_density, "LiDAR pulses per m^2")->capture_default_str();
  cmd->add_option("--photo-density", s->photo_density,
                  "Photogrammetric surface samples per m^2 (before thinning)")
      ->capture_default_str();
  cmd->add_option("--max-rotation", s->misalignment.max_rotation_deg, "Degrees")
      ->capture_default_str();
  cmd->add_option("--max-translation", s->misalignment.max_translation_m, "Metres")
      ->capture_default_str();
  cmd->add_option("--scale-ppm", s->misalignment.max_scale_ppm,
                  "Also scale the photogrammetry by up to this many parts per million (either "
                  "sign; photogrammetry without ground control)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e5));
  cmd->add_option("--doming", s->doming_m,
                  "Bend the photogrammetry: a bowl this deep from the centre to the corners (m)")
      ->capture_default_str();
  cmd->add_option("--drift", s->drift_deg_per_km,
                  "Bend the photogrammetry: heading drift along x (degrees per km from the centre)")
      ->capture_default_str();
  cmd->add_option("OUTDIR", *dir, "Folder for lidar.las, photo.las and gt.txt")->required();
  cmd->callback([=] {
    const sim::Scene scene = sim::MakeScene(*s);
    fs::create_directories(*dir);
    WriteScene(scene, *dir);
    std::fprintf(stderr, "scene %llu: %zu LiDAR, %zu photogrammetry points in %s\n",
                 static_cast<unsigned long long>(s->seed), scene.lidar.size(), scene.photo.size(),
                 dir->c_str());
  });
}

void AddMetrics(CLI::App& app) {
  auto* cmd = app.add_subcommand("metrics",
                                 "NN-RMSE, DSM difference and (with --gt) RRE, RTE, "
                                 "RMSE-T of a source / target pair");
  auto o = std::make_shared<MetricsOptions>();
  auto transform = std::make_shared<std::string>(), gt = std::make_shared<std::string>();
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("--source", o->source, "Source cloud")->required();
  cmd->add_option("--target", o->target, "Target cloud")->required();
  cmd->add_option("--transform", *transform, "4x4 source-to-target transform file");
  cmd->add_option("--gt", *gt, "4x4 ground-truth transform file");
  cmd->add_option("--dsm-png", o->dsm_png, "Write the DSM difference heat map (before | after)");
  cmd->add_option("--cell", o->cell, "DSM cell size (m)")->capture_default_str();
  cmd->add_option("--cap", o->cap, "Leave out NN distances above this (m) in nn_rmse_capped")
      ->capture_default_str();
  cmd->add_option("--source-crs", o->unify.source_crs, "Override the source CRS");
  cmd->add_option("--target-crs", o->unify.target_crs, "Override the target CRS");
  cmd->add_flag("--force-crs", o->unify.force, "Accept a CRS on one side only");
  cmd->add_flag("--json", *as_json, "Print one JSON object");
  cmd->callback([=] {
    if (!transform->empty()) o->transform = sim::ReadTransform(*transform);
    if (!gt->empty()) o->gt = sim::ReadTransform(*gt);
    const json j = ComputeMetrics(*o);
    if (*as_json) {
      std::cout << j.dump() << "\n";
    } else {
      std::cout << j.dump(2) << "\n";
    }
  });
}

}  // namespace

void AddPrepCommands(CLI::App& app) {
  AddFilterGround(app);
  AddSimulate(app);
  AddScene(app);
  AddMetrics(app);
}

}  // namespace lprnet::cli
