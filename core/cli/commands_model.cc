// train, embed and probe.
#include <unistd.h>

#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/blocks.h"
#include "lprnet/model/model.h"
#include "lprnet/model/train.h"
#include "lprnet/preprocess/unify.h"

namespace lprnet::cli {
namespace {

using nlohmann::json;

// One redrawn line on a terminal; nothing when stderr is a file or pipe.
void ProgressBar(const model::TrainProgress& p) {
  if (!::isatty(STDERR_FILENO)) return;
  const int width = 30;
  const int done = static_cast<int>(width * p.step / std::max<long>(1, p.steps));
  std::fprintf(stderr, "\r[%.*s%*s] step %ld/%ld epoch %d/%d loss %.4f lr %.2e eta %.0fs ", done,
               "##############################", width - done, "", p.step, p.steps, p.epoch,
               p.epochs, p.loss, p.learning_rate, p.eta_s);
  if (p.step == p.steps) std::fprintf(stderr, "\n");
}

void AddTrain(CLI::App& app) {
  auto* cmd = app.add_subcommand("train", "Self-supervised training on unlabelled clouds");
  auto s = std::make_shared<model::TrainSettings>();
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("--data", s->data, "Training clouds (LiDAR and photogrammetric alike)")
      ->required();
  cmd->add_option("--preset", s->preset, "small | paper")
      ->capture_default_str()
      ->check(CLI::IsMember({"small", "paper"}));
  cmd->add_option("--objective", s->objective,
                  "mae | pose | mae+pose | anchor | mae+anchor | lk (lk: soft models trained "
                  "through unrolled IC-LK; default: the --init model's, else pose)")
      ->check(CLI::IsMember({"mae", "pose", "mae+pose", "anchor", "mae+anchor", "lk"}));
  cmd->add_option("--ball-radius", s->ball_radius_m, "Patch radius of ball grouping (m)");
  cmd->add_option("--input-points", s->input_points,
                  "Points per block the network sees (fresh models; 0 keeps the preset's)");
  cmd->add_option("--groups", s->groups, "Patches per block (fresh models; 0 keeps the preset's)");
  cmd->add_option("--embed-dim", s->embed_dim,
                  "PointNet embedding width per patch (fresh models; 0 keeps the preset's; the "
                  "per-member products, most of a solve's cost, scale with it)");
  cmd->add_option("--group-size", s->group_size,
                  "Points per patch (fresh models; 0 keeps the preset's)");
  cmd->add_option("--levels", s->levels,
                  "Soft models: coarse-to-fine levels (fresh models; issue 12)");
  cmd->add_option("--solve-levels", s->solve_levels,
                  "Soft models: how many of the levels the solver runs, the finest last (fresh "
                  "models; 0: all)");
  cmd->add_option("--centres", s->centres,
                  "own | anchored: compare clouds around the reference's patch centres (fresh "
                  "models; anchored trains with the anchor objective)")
      ->check(CLI::IsMember({"own", "anchored"}));
  cmd->add_option("--anchor-min-shift", s->anchor_min_shift_m,
                  "anchor objective: smallest drawn shift, m (log-uniform up to 2 m)")
      ->capture_default_str();
  cmd->add_option("--anchor-min-rotation", s->anchor_min_rotation_deg,
                  "anchor objective: smallest drawn rotation, degrees (log-uniform up to 20)")
      ->capture_default_str();
  cmd->add_option("--grouping", s->grouping,
                  "Table V switch: knn | msfps, or ball (KNN cut at --ball-radius) or soft "
                  "(weighted members, anchored; fresh models)");
  cmd->add_option("--embedding", s->embedding, "Table V switch: pe | fe | re (fresh models)");
  cmd->add_option("--integrator", s->integrator,
                  "Table V switch: smlp | transformer (fresh models)");
  auto reach = std::make_shared<double>(1.0);
  auto* reach_opt = cmd->add_option("--lk-reach", *reach,
                                    "lk objective: largest drawn misalignment, in patch radii "
                                    "(default: the --init model's, else 1)")
                        ->check(CLI::Range(0.05, 10.0));
  auto surface_share = std::make_shared<double>(0.0);
  auto* surface_opt = cmd->add_option("--lk-surface-share", *surface_share,
                                      "lk objective: share of samples whose moving view is a "
                                      "simulated surface model (photogrammetry against LiDAR; "
                                      "default: the --init model's, else 0)")
                          ->check(CLI::Range(0.0, 1.0));
  auto surface_reference = std::make_shared<double>(0.5);
  auto* reference_opt =
      cmd->add_option("--lk-surface-reference", *surface_reference,
                      "lk objective: those samples compare with the LiDAR view's highest point "
                      "per cell of this size (m), as the solver compares a surface model (0: the "
                      "whole view; default: the --init model's, else 0.5)")
          ->check(CLI::Range(0.0, 5.0));
  cmd->add_option("--lk-coverage", s->lk_coverage,
                  "lk objective: leave out tokens the moving view covers with under this share "
                  "of the reference's member weight, as the solver does (0: every token)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.95));
  cmd->add_flag("--lk-mask-attention", s->lk_mask_attention,
                "lk objective, fresh soft models: those tokens are left out of attention too "
                "(the solver then does the same)");
  auto view_noise = std::make_shared<double>(0.03), view_occlusion = std::make_shared<double>(0.2);
  auto* noise_opt = cmd->add_option("--view-noise", *view_noise,
                                    "anchor and lk objectives: Gaussian noise of the training "
                                    "views (m; default: the --init model's, else 0.03)")
                        ->check(CLI::Range(0.0, 1.0));
  auto* occlusion_opt =
      cmd->add_option("--view-occlusion", *view_occlusion,
                      "anchor and lk objectives: largest share of a block an occlusion disc "
                      "hides in a view (default: the --init model's, else 0.2)")
          ->check(CLI::Range(0.0, 0.9));
  // Set only when given: unset, a fine-tune continues its model's recipe.
  cmd->add_option_function<double>(
         "--lk-robust-scale", [s](const double& v) { s->lk_robust_scale = v; },
         "lk objective: weight each unrolled step's token residuals as the solver does (Huber "
         "about the median token, this many times it; 0: least squares; default: the --init "
         "model's, else 0)")
      ->check(CLI::Range(0.0, 10.0));
  auto unroll = std::make_shared<int>(4);
  auto* unroll_opt = cmd->add_option("--unroll-steps", *unroll,
                                     "pose and lk objectives: IC-LK steps unrolled per sample "
                                     "(default: the --init model's, else 4)")
                         ->check(CLI::Range(1, 32));
  cmd->add_option("--epochs", s->epochs, "Epochs")->capture_default_str();
  cmd->add_option("--steps", s->steps, "Total steps (overrides epochs)");
  cmd->add_option("--batch", s->batch, "Blocks per step")->capture_default_str();
  cmd->add_option("--lr", s->learning_rate,
                  "Initial learning rate (cosine decay; 0: 1e-3 for a fresh model, 1e-4 for a "
                  "fine-tune with --init)")
      ->capture_default_str();
  cmd->add_option("--seed", s->seed, "Seed")->capture_default_str();
  cmd->add_option("--out", s->out, "Model directory to write")->required();
  cmd->add_flag("--resume", s->resume, "Continue from OUT.checkpoint");
  cmd->add_option("--init", s->init, "Start from this model directory (fine-tuning)");
  cmd->add_flag("--json", *as_json, "Print one final JSON object");
  cmd->callback([=] {
    if (surface_opt->count()) s->lk_surface_share = *surface_share;
    if (reference_opt->count()) s->lk_surface_reference_m = *surface_reference;
    if (unroll_opt->count()) s->unroll_steps = *unroll;
    if (reach_opt->count()) s->lk_reach = *reach;
    if (noise_opt->count()) s->view_noise_m = *view_noise;
    if (occlusion_opt->count()) s->view_occlusion_max = *view_occlusion;
    s->progress = ProgressBar;
    const Stopwatch clock;
    const model::TrainResult r = model::Train(*s);
    const json j = {{"loss_first", r.loss_first},
                    {"loss_last", r.loss_last},
                    {"steps", r.steps},
                    {"blocks", r.blocks},
                    {"out", r.out},
                    {"objective", r.objective},
                    {"seconds", clock.Ms() / 1000}};
    if (*as_json) {
      std::cout << j.dump() << "\n";
    } else {
      std::printf("trained %ld steps on %ld blocks: loss %.4f -> %.4f, model in %s\n", r.steps,
                  r.blocks, r.loss_first, r.loss_last, r.out.c_str());
    }
  });
}

// The central block of a file, grouped as the model expects.
patch::PatchSet CentralBlock(const model::Model& m, const std::string& file) {
  cloud::PointCloud c = io::ReadCloud(file);
  preprocess::ToMetres(c);
  return patch::Group(model::CentralBlock(c, m.config().block_size_m, m.config().scale_m,
                                          static_cast<std::size_t>(m.config().group_size)),
                      m.Grouping());
}

void AddEmbed(CLI::App& app) {
  auto* cmd = app.add_subcommand("embed", "Registration feature of a file's central block");
  auto dir = std::make_shared<std::string>(), file = std::make_shared<std::string>();
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("--model", *dir, "Model directory")->required();
  cmd->add_option("FILE", *file, "Point cloud")->required();
  cmd->add_flag("--json", *as_json, "Print one JSON object");
  cmd->callback([=] {
    const model::Model m = model::Model::Load(*dir);
    const Eigen::VectorXf f = m.Features({CentralBlock(m, *file)})[0];
    const json j = {{"size", f.size()}, {"norm", f.norm()}, {"preset", m.config().preset}};
    if (*as_json) {
      std::cout << j.dump() << "\n";
    } else {
      std::printf("feature: %ld values, norm %.6f\n", static_cast<long>(f.size()), f.norm());
    }
  });
}

void AddProbe(CLI::App& app) {
  auto* cmd = app.add_subcommand("probe", "Feature mismatch of two views against yaw, tilt, shift");
  auto dir = std::make_shared<std::string>(), file = std::make_shared<std::string>();
  auto seed = std::make_shared<uint64_t>(1);
  auto as_json = std::make_shared<bool>(false);
  cmd->add_option("--model", *dir, "Model directory")->required();
  cmd->add_option("FILE", *file, "Point cloud")->required();
  cmd->add_option("--seed", *seed, "Seed of the two views")->capture_default_str();
  auto coverage = std::make_shared<double>(patch::kMinCoverage);
  cmd->add_option("--coverage", *coverage,
                  "Soft models: compare only tokens the moved view covers with this share of the "
                  "reference's weight, as the solve does (0: every token)")
      ->check(CLI::Range(0.0, 0.95))
      ->capture_default_str();
  auto robust = std::make_shared<double>(patch::kRobustScale);
  cmd->add_option("--robust-scale", *robust,
                  "Soft anchored models: weigh token residuals as the solve's IRLS does (Huber "
                  "about this many times the median covered token; 0: the plain norm)")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_flag("--json", *as_json, "Print one JSON object");
  cmd->callback([=] {
    const model::Model m = model::Model::Load(*dir);
    cloud::PointCloud c = io::ReadCloud(*file);
    preprocess::ToMetres(c);
    const model::ProbeResult r = model::Probe(m, c, *seed, *coverage, *robust);
    const json j = {{"yaw_deg", r.yaw_deg},          {"mismatch", r.mismatch},
                    {"tilt_deg", r.tilt_deg},        {"tilt_mismatch", r.tilt_mismatch},
                    {"shift_m", r.shift_m},          {"shift_mismatch", r.shift_mismatch},
                    {"robust_scale", r.robust_scale}};
    if (*as_json) {
      std::cout << j.dump() << "\n";
      return;
    }
    std::printf("offset   yaw mismatch  tilt mismatch\n");
    for (std::size_t i = 0; i < r.yaw_deg.size(); ++i) {
      std::printf("%+5.0f deg  %10.4f  %12.4f\n", r.yaw_deg[i], r.mismatch[i], r.tilt_mismatch[i]);
    }
    std::printf("shift     mismatch\n");
    for (std::size_t i = 0; i < r.shift_m.size(); ++i) {
      std::printf("%+5.2f m  %10.4f\n", r.shift_m[i], r.shift_mismatch[i]);
    }
  });
}

}  // namespace

void AddModelCommands(CLI::App& app) {
  AddTrain(app);
  AddEmbed(app);
  AddProbe(app);
}

}  // namespace lprnet::cli
