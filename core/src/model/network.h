// The LPRnet network in libtorch (internal: torch stays out of public headers).
#pragma once

#include <torch/torch.h>

#include <vector>

#include "lprnet/model/config.h"
#include "lprnet/patch/patch.h"

namespace lprnet::model::detail {

/// Grouped blocks as tensors: centres (B, G, 3) and relative points (B, G, k, 3).
struct Batch {
  torch::Tensor centres;
  torch::Tensor relative;
  torch::Tensor weight;   ///< (B, G, k) member weights of soft patches; undefined otherwise.
  torch::Tensor ignored;  ///< (B, G) bool: tokens left out of attention; undefined: none.
};

/// Stacks patch sets (all with the same G and k) into a batch.
Batch ToBatch(const std::vector<patch::PatchSet>& sets);
/// Moves every block b rigidly by rotation (B, 3, 3) and translation (B, 3); differentiable.
Batch MoveBatch(const Batch& batch, const torch::Tensor& rotation,
                const torch::Tensor& translation);
/// Concatenates batches along the batch dimension.
Batch Cat(const std::vector<Batch>& parts);

/// SE(3) exponential of twists (B, 6) = (rotation, translation) into (B, 4, 4), with the
/// small-angle series near zero so gradients stay finite.
torch::Tensor Se3Exp(const torch::Tensor& twist);

/// Eq. 2: L2 Chamfer distance of predicted and true patches (M, k, 3), averaged over patches.
torch::Tensor ChamferL2(const torch::Tensor& predicted, const torch::Tensor& truth);

// Pre-norm transformer block (libtorch 1.13's TransformerEncoderLayer has no norm_first).
struct BlockImpl : torch::nn::Module {
  BlockImpl(int width, int heads, double mlp_ratio);
  /// x (B, L, W); `ignored` (B, L) bool keys no token attends to (undefined: none).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& ignored = {});
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::MultiheadAttention attention{nullptr};
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Block);

/// Masked autoencoder with the registration feature embedding (Fig. 2).
struct LprNetImpl : torch::nn::Module {
  explicit LprNetImpl(const ModelConfig& config);

  /// Token embeddings (B, G, W) and the encoder's position embeddings (B, G, W; zero for the
  /// pe / fe variants, which carry position inside the token).
  std::pair<torch::Tensor, torch::Tensor> Embed(const Batch& batch);
  /// Encoder over the given tokens (transformer or shared MLP).
  torch::Tensor Encode(const torch::Tensor& tokens, const torch::Tensor& pos,
                       const torch::Tensor& ignored = {});
  /// Input of the position embedding: the centre, plus sin / cos at octave frequencies.
  torch::Tensor PositionInput(const torch::Tensor& centres) const;
  /// Registration feature (B, 2W): max and mean of the encoder tokens of whole blocks.
  torch::Tensor Feature(const Batch& batch);
  /// Encoded tokens (B, G, W) of whole blocks: the dense feature of anchored comparisons.
  torch::Tensor Tokens(const Batch& batch);
  /// Reconstruction loss of the masked patches; mask (B, G) bool, same count per row.
  torch::Tensor MaeLoss(const Batch& batch, const torch::Tensor& mask);

  ModelConfig config;
  torch::nn::Sequential pos_embed{nullptr}, decoder_pos{nullptr};
  torch::nn::Linear pn1{nullptr}, pn2{nullptr}, pn3{nullptr}, pn4{nullptr}, project{nullptr};
  torch::nn::Sequential flat_mlp{nullptr}, smlp{nullptr};
  torch::nn::ModuleList encoder{nullptr}, decoder{nullptr};
  torch::nn::LayerNorm encoder_norm{nullptr}, decoder_norm{nullptr};
  torch::nn::Linear head{nullptr};
  torch::Tensor mask_token;
};
TORCH_MODULE(LprNet);

}  // namespace lprnet::model::detail
