// Self-supervised training: the paper's masked reconstruction (mae), a pose-aware objective
// (pose) and both (mae+pose); checkpoints, exact resume, progress and cancellation.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/model/model.h"

namespace lprnet::model {

/// Progress of a run, reported after every step.
struct TrainProgress {
  int epoch = 0, epochs = 0;
  long step = 0, steps = 0;
  double loss = 0;
  double learning_rate = 0;
  double eta_s = 0;
};

/// Everything a training run needs; no ground truth anywhere.
struct TrainSettings {
  std::vector<std::string> data;  ///< Clouds (any format, LiDAR or photogrammetric).
  std::string preset = "small";
  /// Table V switches over the preset for fresh models ("" keeps the preset's).
  std::string grouping, embedding, integrator;
  double ball_radius_m = 0;        ///< Fresh models with ball grouping; 0 keeps the preset's.
  int input_points = 0;            ///< Fresh models; 0 keeps the preset's.
  int groups = 0, group_size = 0;  ///< Fresh models' patches and members; 0 keeps the preset's.
  int embed_dim = 0;     ///< Fresh models' PointNet embedding width; 0 keeps the preset's.
  int levels = 0;        ///< Fresh soft models: coarse-to-fine levels; 0 keeps the preset's (1).
  int solve_levels = 0;  ///< Fresh soft models: levels the solver runs, finest last (0: all).
  /// mae | pose | mae+pose | anchor | mae+anchor | lk; "" continues the init model's
  /// objective (fresh models: pose).
  std::string objective;
  /// Fresh models: "anchored" groups compared clouds around the reference's centres (issue 12;
  /// the anchor objective needs it); "" keeps the preset's ("own").
  std::string centres;
  int anchor_negatives = 16;         ///< Offsets the anchor objective contrasts with the true pose.
  double anchor_min_shift_m = 0.05;  ///< Smallest drawn shift (log-uniform up to 2 m).
  double anchor_min_rotation_deg = 1.0;  ///< Smallest drawn rotation (log-uniform up to 20 deg).
  /// lk objective: largest drawn misalignment, in patch radii of the level drawn. Unset: the
  /// init model's recorded one, else 1.
  std::optional<double> lk_reach;
  /// lk objective: share of items whose moving view is a simulated surface model (hetero
  /// training: LiDAR against photogrammetry, still no ground truth).
  /// Unset: the init model's recorded share, else 0.
  std::optional<double> lk_surface_share;
  /// lk objective: such items compare with the LiDAR view's highest point per cell of this
  /// size, as the solver compares a surface model (RegisterSettings::learned_target_surface_m);
  /// 0 compares with the whole LiDAR view. Unset: the init model's (0 where it records none,
  /// as the models before session 16), else 0.5.
  std::optional<double> lk_surface_reference_m;
  /// Views of a block (the anchor and lk objectives): Gaussian noise (m) and the largest share
  /// of the block an occlusion disc hides. Unset: the init model's recorded ones, else 0.03 and
  /// 0.2 (the models before session 17).
  std::optional<double> view_noise_m, view_occlusion_max;
  /// lk objective: tokens whose moving side holds under this share of the reference side's
  /// member weight are left out of each unrolled step, as the solver leaves them out
  /// (IclkSettings::min_coverage, the default: trained as it is served); 0 counts every token.
  double lk_coverage = patch::kMinCoverage;
  /// lk objective: each unrolled step weights the tokens' residuals as the solver does
  /// (IclkSettings::robust_scale: Huber about the median covered token), trained as served;
  /// 0: least squares (the models before session 19). Unset: the init model's, else 0.
  std::optional<double> lk_robust_scale;
  /// lk objective, fresh soft transformer models: those tokens are also left out of attention
  /// on both sides (ModelConfig::mask_uncovered; needs lk_coverage > 0).
  bool lk_mask_attention = false;
  int epochs = 300;
  long steps = 0;  ///< > 0: total steps instead of epochs x blocks / batch.
  int batch = 4;
  /// Items per forward/backward pass; gradients accumulate over the batch (the same step), and
  /// cancellation is checked between micro-batches.
  int micro_batch = 4;
  /// AdamW, cosine decay to zero; 0: 1e-3 for a fresh model, 1e-4 for a fine-tune (--init),
  /// whose model already sits in a minimum that a restart at 1e-3 leaves (docs/BENCHMARKS.md).
  double learning_rate = 0;
  double weight_decay = 0.05;
  uint64_t seed = 1;
  std::string out;      ///< Model directory to write.
  bool resume = false;  ///< Continue from <out>.checkpoint.
  std::string init;     ///< Start from this model directory (fine-tuning).
  // Pose objective (beyond the paper; PointNetLK / FMR-style unrolled IC-LK).
  std::optional<int> unroll_steps;  ///< Unset: the init model's recorded count, else 4.
  double max_rotation_deg = 30.0;
  double max_translation_m = 2.0;
  double translation_weight = 20.0;  ///< Weight of the translation part of ||g_est g_true^-1 - I||.
  double agreement_weight = 1.0;     ///< Features of both views agree at the true pose.
  double mae_weight = 1.0;           ///< For mae+pose.
  double pose_weight = 1.0;
  std::function<void(const TrainProgress&)> progress;
  /// Called after each micro-batch with the items of the step done so far and the batch.
  std::function<void(int done, int batch)> micro_progress;
  const std::atomic<bool>* cancel = nullptr;  ///< Checked between micro-batches.
};

/// Outcome of a run.
struct TrainResult {
  double loss_first = 0;   ///< Mean loss of the first steps (up to 5).
  double loss_last = 0;    ///< Mean loss of the last steps (up to 5).
  long steps = 0;          ///< Steps done in total (including resumed ones).
  long blocks = 0;         ///< Blocks in the dataset.
  bool cancelled = false;  ///< Stopped by the flag; a checkpoint was written, no model.
  std::string out;
  std::string objective;  ///< The objective trained with (the init model's when not named).
};

/// Why `objective` cannot train a model of this config ("" when it can).
std::string ObjectiveMismatch(const ModelConfig& config, const std::string& objective);

/// Trains and writes the model directory (and a checkpoint per epoch) atomically; throws
/// std::invalid_argument for unusable settings or data.
TrainResult Train(const TrainSettings& settings);

/// Feature mismatch between two views of a cloud's central block against pose offsets.
struct ProbeResult {
  std::vector<double> yaw_deg, mismatch;  ///< Yaw offsets and the relative mismatch.
  std::vector<double> tilt_deg, tilt_mismatch;
  std::vector<double> shift_m, shift_mismatch;
  double robust_scale = 0;  ///< The Huber scale applied (0: the plain norm, or no tokens to weigh).
};

/// Two independently subsampled, occluded and noised views of the central block; mismatch =
/// ||F(A) - F(offset * B)|| / ||F(A)|| for yaw and tilt in -30..30 deg and shifts in -2..2 m.
/// Soft models compare only the tokens B covers with >= min_coverage of A's weight at the truth,
/// as the solve does (0: every token), and weigh their residuals as its IRLS does
/// (patch::RobustTokenWeights at each offset; robust_scale 0: the plain norm).
ProbeResult Probe(const Model& model, const cloud::PointCloud& cloud_in_metres, uint64_t seed = 1,
                  double min_coverage = patch::kMinCoverage,
                  double robust_scale = patch::kRobustScale);

}  // namespace lprnet::model
