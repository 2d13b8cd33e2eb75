// bench: named methods on simulated pairs from real LiDAR or on the real cross-source pair;
// writes bench.json, bench.md and bench.png into --out.
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli_util.h"
#include "commands.h"
#include "lprnet/io/atomic_file.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/report.h"
#include "torch_plugin.h"

namespace lprnet::cli {
namespace {

void WriteText(const std::filesystem::path& path, const std::string& text) {
  io::WriteFileAtomically(path.string(), text);
}

}  // namespace

void AddBenchCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand("bench",
                                 "Compare methods on paper / hetero pairs from real LiDAR or on "
                                 "the real cross-source pair");
  auto o = std::make_shared<pipeline::BenchOptions>();
  auto methods = std::make_shared<std::string>("default,paper,icp");
  auto out = std::make_shared<std::string>(), model_dir = std::make_shared<std::string>();
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("--protocol", o->protocol,
                  "paper | hetero | surface | cross | scene | quality (the verdict on positive "
                  "and negative pairs, default chain)")
      ->capture_default_str();
  cmd->add_option("--max-rotation", o->max_rotation_deg,
                  "paper / hetero / surface: largest misalignment rotation (degrees)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 90.0));
  cmd->add_option("--max-translation", o->max_translation_m,
                  "paper / hetero / surface: largest misalignment shift (m)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 50.0));
  cmd->add_option("--scale-ppm", o->max_scale_ppm,
                  "largest scale error of the source (ppm, either sign; not for cross)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e5));
  auto transform_kind = std::make_shared<std::string>("rigid");
  cmd->add_option("--transform", *transform_kind,
                  "rigid, or similarity: every method also solves the scale")
      ->check(CLI::IsMember({"rigid", "similarity"}))
      ->capture_default_str();
  auto without_ground = std::make_shared<bool>(false);
  cmd->add_flag("--learned-without-ground", *without_ground,
                "Learned methods solve on the non-ground points only, as the paper does");
  cmd->add_option("--scene-size", o->scene_size_m, "Edge of the generated scenes (scene, m)")
      ->capture_default_str();
  cmd->add_option("--methods", *methods,
                  "Comma-separated: start (not registered), default, default+surface, "
                  "default+dsm (heights matched always), default-dsm (never), "
                  "default+learned, learned (in place of the coarse stage), paper, "
                  "lprnet-alone, our-icp, fmr, "
                  "pointnetlk, icp, icp-plane, gicp, ndt, fpfh-ransac, robust-icp")
      ->capture_default_str();
  cmd->add_option("--out", *out, "Folder for bench.json, bench.md and bench.png")->required();
  cmd->add_option("--pairs", o->pairs, "Pairs (paper / hetero)")->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of the first pair")->capture_default_str();
  o->data_dir = LPRNET_BENCH_DATA;
  cmd->add_option("--data", o->data_dir, "Folder of the real clouds (lidar/, cross_source/)")
      ->capture_default_str();
  cmd->add_option("--source", o->cross_source,
                  "cross: the source's files or folders, read as one cloud (default: the "
                  "shipped DSM)")
      ->expected(1, -1);
  cmd->add_option("--target", o->cross_target,
                  "cross: the target's files or folders, e.g. LiDAR tiles (default: the shipped "
                  "pc.las)")
      ->expected(1, -1);
  cmd->add_option("--clouds", o->clouds,
                  "paper / hetero / surface: cut the pairs' 60 m tiles from these files in turn "
                  "(e.g. your own, before and after a fine-tune on them; default: the shipped "
                  "autzen_trim, pc.las and Haus29 under --data)")
      ->expected(1, -1);
  cmd->add_option("--pairs-out", o->pairs_out,
                  "paper / hetero / surface / scene: also write each pair to "
                  "DIR/pair_NNN/{source,target}.las and gt.txt (reproduce a run with lprnet "
                  "register)");
  cmd->add_option("--model", *model_dir, "Model directory (default: the embedded model)");
  cmd->add_flag("--json", *as_json, "Print the JSON result");
  cmd->callback([=] {
    o->transform = pipeline::ParseTransformKind(*transform_kind);
    o->learned_with_ground = !*without_ground;
    if ((!o->cross_source.empty() || !o->cross_target.empty()) && o->protocol != "cross")
      throw std::invalid_argument("--source / --target name the pair of --protocol cross");
    o->methods.clear();
    std::stringstream list(*methods);
    for (std::string m; std::getline(list, m, ',');)
      if (!m.empty()) o->methods.push_back(m);
    const bool tty = isatty(STDERR_FILENO);
    o->progress = [tty](int done, int total) {
      if (tty) std::fprintf(stderr, "\rbench: %d / %d registrations", done, total);
      if (tty && done == total) std::fprintf(stderr, "\n");
    };
    // --model replaces the embedded model; fmr / pointnetlk keep their own.
    const std::string named = *model_dir;
    o->solver = [named](pipeline::Method m) {
      return LoadLearnedSolver(ModelDirFor(m, pipeline::IsLearnedVariant(m) ? "" : named));
    };
    const std::filesystem::path dir(*out);
    // bench.json and bench.md into --out; the JSON or the Markdown on stdout.
    const auto report = [&](const nlohmann::json& j, const std::string& md) {
      std::filesystem::create_directories(dir);
      WriteText(dir / "bench.json", j.dump(2) + "\n");
      WriteText(dir / "bench.md", md);
      std::cout << (*as_json ? j.dump() + "\n" : md);
    };
    if (o->protocol == "quality") {
      // The default chain on positive and negative pairs: the verdict's calibration.
      const pipeline::QualityBenchResult q = pipeline::RunQualityBench(*o);
      report(pipeline::QualityBenchJson(q), pipeline::QualityMarkdown(q));
      return;
    }
    const pipeline::BenchResult r = pipeline::RunBench(*o);
    report(pipeline::BenchJson(r), pipeline::BenchMarkdown(r));
    pipeline::WriteBenchChart(r, (dir / "bench.png").string());
  });
}

}  // namespace lprnet::cli
