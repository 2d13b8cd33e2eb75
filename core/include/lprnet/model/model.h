// A trained (or fresh) LPRnet network with its configuration and metadata; weights stay
// resident and inference is batched. torch stays behind this header.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/model/config.h"
#include "lprnet/patch/patch.h"

namespace lprnet::model {

/// What a model directory records about its training.
struct ModelMetadata {
  std::string name;
  std::string version;
  std::string objective;  ///< mae | pose | mae+pose | anchor | mae+anchor | lk
  /// The recipe a fine-tune continues unless told otherwise (0 / -1: not recorded).
  int unroll_steps = 0;
  double lk_surface_share = -1;
  /// lk models with surface items: the cell of the LiDAR reference's upper surface (-1: the
  /// whole LiDAR view, or not recorded).
  double lk_surface_reference_m = -1;
  /// anchor / lk models: their training views' noise (m) and occlusion share (-1: not
  /// recorded, i.e. 0.03 and 0.2).
  double view_noise_m = -1, view_occlusion_max = -1;
  double lk_reach = -1;  ///< lk models: the largest drawn misalignment in radii (-1: 1).
  /// lk models trained with the solver's robust token weights: their Huber scale (-1: least
  /// squares, the models before session 19).
  double lk_robust_scale = -1;
  long steps = 0;
  int epochs = 0;
  double loss_first = 0;
  double loss_last = 0;
  std::string data_summary;  ///< Files, points and blocks trained on.
  std::string created;       ///< UTC time, ISO 8601.
};

/// The network and its settings. Copies share the same resident weights.
class Model {
 public:
  /// Fresh weights from a seed (deterministic).
  static Model Create(const ModelConfig& config, uint64_t seed);
  /// Loads a model directory (config.json, weights.pt, metadata.json); throws std::runtime_error
  /// with the reason when something is missing or does not match the config.
  static Model Load(const std::string& dir);
  /// Loads <root>/<name>/<version>; version "latest" picks the highest version name.
  static Model LoadFromRepository(const std::string& root, const std::string& name,
                                  const std::string& version = "latest");
  /// Writes the model directory atomically (a temporary folder renamed into place).
  void Save(const std::string& dir, const ModelMetadata& metadata) const;

  const ModelConfig& config() const;
  const ModelMetadata& metadata() const;
  void set_metadata(const ModelMetadata& metadata);
  /// Length of the registration feature (2 x width: max and mean of the encoder tokens).
  std::size_t FeatureSize() const;
  /// Grouping the network was trained with.
  patch::GroupSettings Grouping() const;
  /// Registration features of whole (unmasked) blocks, one forward pass for all.
  std::vector<Eigen::VectorXf> Features(const std::vector<patch::PatchSet>& blocks) const;
  /// Per-token features of whole blocks, flattened (groups x width): what anchored models
  /// compare (config().centres == "anchored").
  /// `ignored` (one flag per token, the same for every block; empty: none) leaves tokens out of
  /// attention (config().mask_uncovered).
  std::vector<Eigen::VectorXf> TokenFeatures(const std::vector<patch::PatchSet>& blocks,
                                             const std::vector<uint8_t>& ignored = {}) const;
  /// The feature the model registers with: pooled, or per-token for anchored models.
  std::vector<Eigen::VectorXf> CompareFeatures(const std::vector<patch::PatchSet>& blocks,
                                               const std::vector<uint8_t>& ignored = {}) const;
  /// Features of one grouped block under each rigid motion (4x4, network frame), batched; the
  /// patches are moved, not regrouped (grouping is equivariant).
  std::vector<Eigen::VectorXf> FeaturesUnderMotions(
      const patch::PatchSet& block, const std::vector<Eigen::Matrix4f>& motions) const;
  /// Number of trainable parameters.
  std::size_t ParameterCount() const;

  struct Impl;
  /// Internal (the trainer works on the network directly).
  Impl& impl() const { return *impl_; }

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace lprnet::model
