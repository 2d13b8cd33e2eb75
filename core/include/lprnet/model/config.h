// Network configuration: the presets and the ablation switches of the paper's Table V.
// Kept as JSON beside the weights. No torch here.
#pragma once

#include <string>

namespace lprnet::model {

/// Sizes and switches of one LPRnet network.
struct ModelConfig {
  std::string preset = "small";
  // Patching (Section III.B.1).
  int input_points = 512;          ///< Points per block the network sees (chosen by FPS).
  int groups = 32;                 ///< Patches (tokens) per block.
  int group_size = 16;             ///< Points per patch.
  int scales = 3;                  ///< msFPS scales.
  std::string grouping = "msfps";  ///< knn | msfps | ball | soft (anchored only, issue 12)
  double soft_radius = 2.5;        ///< soft: patch radius in FPS spacings of the level's pool.
  double ball_radius_m = 3.0;      ///< ball: the patches' radius.
  double mask_ratio = 0.6;         ///< Paper: 60 %.
  double block_mask_share = 0.5;   ///< Of the masked patches, share in contiguous regions.
  // Embedding and transformer (Section III.B.2-3).
  std::string embedding = "re";            ///< pe | fe | re
  std::string integrator = "transformer";  ///< smlp | transformer
  int embed_dim = 128;                     ///< Patch embedding size before projection to the width.
  int width = 96;
  int heads = 4;
  int encoder_depth = 3;
  int decoder_depth = 1;
  double mlp_ratio = 4.0;
  int pos_frequencies = 0;  ///< > 0: sin/cos features of the centres at octave frequencies.
  std::string pooling = "max+mean";  ///< Registration feature: max | mean | max+mean
  /// Where two clouds are compared (IC-LK, probe, training): "own" groups each around its own
  /// FPS centres (the paper, PointNetLK); "anchored" groups the moving cloud around the
  /// reference's centres and compares per-token features (issue 12), so a shift shows.
  std::string centres = "own";
  /// Soft models: coarse-to-fine levels of IC-LK (patch::SoftLevels: FPS pools 4x smaller per
  /// coarser level); training draws a level per sample. 1: the finest only.
  int levels = 1;
  /// Soft models with levels: how many of them IC-LK solves, the finest last (0: all;
  /// IclkSettings::levels overrides). A model may serve faster on its finer levels at the same
  /// figures (models/default/4 solves three of four; docs/BENCHMARKS.md).
  int solve_levels = 0;
  /// Soft transformer models: tokens the moving cloud does not cover (IclkSettings::
  /// min_coverage) are left out of attention on both sides, so the covered tokens the solve
  /// compares carry nothing of the missing ones (issue 12: trained so, served so).
  bool mask_uncovered = false;
  // Data frame: blocks of block_size_m, centred, divided by scale_m.
  double block_size_m = 40.0;
  double scale_m = 20.0;

  /// The named preset: "paper" (exact sizes of the paper) or "small" (fast on 2 CPU cores).
  static ModelConfig Preset(const std::string& name);
  /// JSON text of every field.
  std::string ToJson() const;
  /// Parses JSON written by ToJson; unknown or invalid values throw std::invalid_argument.
  static ModelConfig FromJson(const std::string& json);
  /// Throws std::invalid_argument with the first inconsistency (e.g. width % heads != 0).
  void Validate() const;
};

}  // namespace lprnet::model
