// register: the whole chain on two files, with the default model unless one is named.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "cli_util.h"
#include "commands.h"
#include "lprnet/io/atomic_file.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/piecewise.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/pipeline/report.h"
#include "lprnet/preprocess/side.h"
#include "torch_plugin.h"

namespace lprnet::cli {

using nlohmann::json;

void AddRegisterCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand("register",
                                 "Register a source cloud (e.g. photogrammetry) onto a "
                                 "target (e.g. LiDAR)");
  auto source = std::make_shared<std::vector<std::string>>(),
       target = std::make_shared<std::vector<std::string>>();
  auto model_dir = std::make_shared<std::string>(), fused = std::make_shared<std::string>();
  auto report = std::make_shared<std::string>();
  auto s = std::make_shared<pipeline::RegisterSettings>();
  auto no_refine = std::make_shared<bool>(false), refine = std::make_shared<bool>(false);
  auto keep_ground = std::make_shared<bool>(false), as_json = std::make_shared<bool>(false);
  cmd->add_option("--source", *source,
                  "Cloud to move: one or more files or folders of them, read as one cloud")
      ->required()
      ->expected(1, -1);
  cmd->add_option("--target", *target,
                  "Reference cloud: one or more files or folders (e.g. 1 km LiDAR tiles); only "
                  "what lies near the source's footprint is read")
      ->required()
      ->expected(1, -1);
  cmd->add_option("--model", *model_dir, "Model directory (default: the embedded model)");
  cmd->add_flag("--refine", *refine, "Refine with trimmed ICP (default)");
  cmd->add_flag("--no-refine", *no_refine, "Report the learned solve without refinement");
  cmd->add_flag("--keep-ground", *keep_ground, "Do not remove ground (CSF) before solving");
  auto no_learned = std::make_shared<bool>(false), learned = std::make_shared<bool>(false);
  cmd->add_flag("--learned", *learned,
                "Add the paper's learned solve (the model) before ICP; off by default");
  cmd->add_flag("--no-learned", *no_learned, "Skip the learned solve (the default)");
  auto without_ground = std::make_shared<bool>(false);
  cmd->add_flag("--learned-without-ground", *without_ground,
                "The learned solve sees the non-ground points only, as the paper's (it sees "
                "the ground too by default)");
  auto method = std::make_shared<std::string>("lprnet");
  cmd->add_option("--method", *method,
                  "lprnet, fmr, pointnetlk (learned, shared-MLP models), or a baseline: icp, "
                  "icp-plane, gicp, ndt, fpfh-ransac, robust-icp")
      ->capture_default_str();
  auto coarse = std::make_shared<std::string>("auto");
  cmd->add_option("--coarse", *coarse,
                  "Coarse stage for large offsets: auto (yaw peaks and the delivered pose, each "
                  "verified by a quick ICP), off, or fallback (off, and the search as well when "
                  "the result is not good: the better result is delivered)")
      ->capture_default_str();
  auto ground_refine = std::make_shared<bool>(false),
       no_ground_refine = std::make_shared<bool>(false);
  cmd->add_flag("--refine-with-ground", *ground_refine,
                "Finish ICP with the ground points (the default)");
  cmd->add_flag("--no-refine-with-ground", *no_ground_refine, "ICP on the non-ground points only");
  cmd->add_option("--icp-gates", s->icp.max_distance_m,
                  "ICP correspondence gates, coarse to fine (m)")
      ->delimiter(',')
      ->capture_default_str();
  auto metric = std::make_shared<std::string>("plane");
  cmd->add_option("--icp-metric", *metric,
                  "ICP minimises distances to the target's local planes (plane) or points (point)")
      ->check(CLI::IsMember({"plane", "point"}))
      ->capture_default_str();
  cmd->add_option("--icp-trim", s->icp.trim, "Share of the closest ICP pairs kept")
      ->capture_default_str();
  cmd->add_option("--icp-points", s->icp.max_points, "Source points ICP uses (evenly strided)")
      ->capture_default_str();
  cmd->add_option("--tile-size", s->tile_size_m, "Tile edge (m)")->capture_default_str();
  cmd->add_option("--learned-target-surface", s->learned_target_surface_m,
                  "For surface-model sources the learned solve compares them with the target's "
                  "highest point per cell of this size (m; 0: the whole target); ICP keeps the "
                  "whole target")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_option("--target-surface", s->target_surface_m,
                  "Solve against the target's upper surface: its highest point per cell of this "
                  "size (m; 0: off), for surface-model sources")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  auto surface_match = std::make_shared<std::string>("auto");
  cmd->add_option("--surface-match", *surface_match,
                  "After ICP, match the source's heights against the target's DSM: auto (for "
                  "sources without intensity or multiple returns, i.e. surface models), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  auto transform_kind = std::make_shared<std::string>("rigid");
  cmd->add_option("--transform", *transform_kind,
                  "rigid, or similarity: also solve one scale factor (photogrammetry without "
                  "ground control); reported as scale and scale_ppm")
      ->check(CLI::IsMember({"rigid", "similarity"}))
      ->capture_default_str();
  auto piecewise = std::make_shared<double>(0);
  cmd->add_option("--piecewise", *piecewise,
                  "Blocks that bend: solve a transform per cell of about CELL_M metres (after "
                  "one for the whole block), reject cells that disagree with their neighbours, "
                  "and warp the source by the field blended between cell centres (0: off)")
      ->check(CLI::Range(0.0, 1e5))
      ->capture_default_str();
  cmd->add_option("-o,--output", *fused, "Write the fused cloud (registered source + target)");
  cmd->add_option("--report", *report, "Write the JSON report to this file");
  cmd->add_option("--source-crs", s->unify.source_crs, "Override the source CRS");
  cmd->add_option("--target-crs", s->unify.target_crs, "Override the target CRS");
  cmd->add_flag("--force-crs", s->unify.force, "Accept a CRS on one side only");
  cmd->add_flag("--json", *as_json, "Print one JSON object");
  auto accept = std::make_shared<std::string>("good");
  cmd->add_option("--accept", *accept,
                  "Lowest verdict whose fused output is written and that exits 0 "
                  "(good, uncertain, failed); a failed verdict exits 3 unless accepted")
      ->check(CLI::IsMember({"good", "uncertain", "failed"}))
      ->capture_default_str();
  cmd->callback([=] {
    s->method = pipeline::ParseMethod(*method);
    s->coarse = pipeline::ParseCoarseMode(*coarse);
    s->icp.metric = pipeline::ParseIcpMetric(*metric);
    s->surface_match = pipeline::ParseSurfaceMatch(*surface_match);
    s->transform = pipeline::ParseTransformKind(*transform_kind);
    if (*refine && *no_refine)
      throw std::invalid_argument("--refine and --no-refine exclude each other");
    s->refine = !*no_refine;
    s->remove_ground = !*keep_ground;
    if (*learned && *no_learned)
      throw std::invalid_argument("--learned and --no-learned exclude each other");
    s->learned = *learned;
    s->learned_with_ground = !*without_ground;
    if (*ground_refine && *no_ground_refine)
      throw std::invalid_argument(
          "--refine-with-ground and --no-refine-with-ground exclude each other");
    s->refine_with_ground = !*no_ground_refine;
    // Only a learned chain loads weights (and the model runtime); fmr / pointnetlk run with
    // their shipped shared-MLP models unless --model names one.
    const bool use_learned = pipeline::IsLearnedVariant(s->method) ||
                             (s->learned && s->method == pipeline::Method::kLprnet);
    const std::shared_ptr<const solve::LearnedSolver> solver =
        use_learned ? LoadLearnedSolver(ModelDirFor(s->method, *model_dir)) : nullptr;
    const preprocess::PairRead sides = preprocess::ReadPair(
        *source, *target, !s->unify.source_crs.empty() || !s->unify.target_crs.empty());
    const preprocess::SideRead &source_side = sides.source, &target_side = sides.target;
    const cloud::PointCloud &src = source_side.cloud, &dst = target_side.cloud;
    std::optional<pipeline::PiecewiseResult> pieces;
    pipeline::RegisterResult r;
    if (*piecewise > 0) {
      pieces = pipeline::RegisterPiecewise(
          src, dst, pipeline::PiecewiseSettings::From(*s, *piecewise), solver.get());
      r = pieces->global;
    } else {
      r = pipeline::Register(src, dst, *s, solver.get());
    }
    json j = pipeline::RegisterJson(r);
    std::optional<cloud::PointCloud> warped;
    if (pieces) j["piecewise"] = pipeline::PiecewiseReport(src, dst, *pieces, *s, &warped);
    j["inputs"] = {{"source", source_side.files},
                   {"target", target_side.files},
                   {"target_skipped", target_side.skipped}};
    const pipeline::Verdict floor = pipeline::ParseVerdict(*accept);
    const bool accepted = pipeline::AtLeast(r.quality.verdict, floor);
    if (!fused->empty() && accepted && r.quality.solved) {
      io::WriteCloud(
          *fused,
          warped ? pipeline::FuseMoved(*warped, dst) : pipeline::Fuse(src, dst, r.transform, *s),
          target_side.las ? &*target_side.las : nullptr);
      j["output"] = *fused;
    } else if (!fused->empty()) {
      j["output_withheld"] = r.quality.solved ? std::string("verdict ") +
                                                    pipeline::VerdictName(r.quality.verdict) +
                                                    " is below --accept " + *accept
                                              : std::string("nothing was solved");
    }
    if (!report->empty()) io::WriteFileAtomically(*report, j.dump(2) + "\n");
    const int status = r.quality.verdict == pipeline::Verdict::kFailed && !accepted ? 3 : 0;
    if (*as_json) {
      std::cout << j.dump() << "\n";
      if (status != 0) throw ExitStatus{status};
      return;
    }
    if (r.quality.solved) {
      std::printf("transform (source -> target):\n");
      for (const auto& row : j["transform"]) {
        std::printf("  %12.8f %12.8f %12.8f %16.4f\n", row[0].get<double>(), row[1].get<double>(),
                    row[2].get<double>(), row[3].get<double>());
      }
      std::printf(
          "NN-RMSE (1 m cap) of the solved points %s -> %s (%.0f %% -> %.0f %% within 1 m; "
          "before ICP %s); %s, %d iterations, %.0f ms\n",
          Metres(r.rmse_initial).c_str(), Metres(r.rmse).c_str(), 100 * r.inliers_initial,
          100 * r.inliers, Metres(r.rmse_unrefined).c_str(),
          r.converged ? "converged" : "not converged", r.iterations, r.ms);
    }
    if (pieces) std::printf("piecewise: %s\n", pipeline::PiecewiseSummary(j["piecewise"]).c_str());
    std::printf("%s", VerdictLines(r.quality).c_str());
    if (j.contains("output_withheld"))
      std::printf("fused output not written: %s\n",
                  j["output_withheld"].get<std::string>().c_str());
    if (status != 0) throw ExitStatus{status};
  });
}

}  // namespace lprnet::cli
