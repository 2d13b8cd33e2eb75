#include "lprnet/model/config.h"

#include <nlohmann/json.hpp>
#include <stdexcept>

namespace lprnet::model {

ModelConfig ModelConfig::Preset(const std::string& name) {
  ModelConfig c;
  if (name == "small") return c;
  if (name == "paper") {
    // Section IV.C.2: embedding 512 projected to 384 wide, 6 heads, MLP ratio 4, encoder 8 and
    // decoder 4 blocks, 60 % masking. The paper gives no patch counts; Point-MAE's 1024
    // points in 64 patches of 32 are used.
    c.preset = "paper";
    c.input_points = 1024;
    c.groups = 64;
    c.group_size = 32;
    c.embed_dim = 512;
    c.width = 384;
    c.heads = 6;
    c.encoder_depth = 8;
    c.decoder_depth = 4;
    return c;
  }
  throw std::invalid_argument("unknown preset '" + name + "' (small | paper)");
}

std::string ModelConfig::ToJson() const {
  const nlohmann::json j = {{"preset", preset},
                            {"input_points", input_points},
                            {"groups", groups},
                            {"group_size", group_size},
                            {"scales", scales},
                            {"grouping", grouping},
                            {"ball_radius_m", ball_radius_m},
                            {"mask_ratio", mask_ratio},
                            {"block_mask_share", block_mask_share},
                            {"embedding", embedding},
                            {"integrator", integrator},
                            {"embed_dim", embed_dim},
                            {"width", width},
                            {"heads", heads},
                            {"encoder_depth", encoder_depth},
                            {"decoder_depth", decoder_depth},
                            {"mlp_ratio", mlp_ratio},
                            {"pooling", pooling},
                            {"centres", centres},
                            {"levels", levels},
                            {"solve_levels", solve_levels},
                            {"mask_uncovered", mask_uncovered},
                            {"soft_radius", soft_radius},
                            {"pos_frequencies", pos_frequencies},
                            {"block_size_m", block_size_m},
                            {"scale_m", scale_m}};
  return j.dump(2);
}

ModelConfig ModelConfig::FromJson(const std::string& text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("model config is not valid JSON: ") + e.what());
  }
  ModelConfig c;
  try {
    c.preset = j.value("preset", c.preset);
    c.input_points = j.value("input_points", c.input_points);
    c.groups = j.value("groups", c.groups);
    c.group_size = j.value("group_size", c.group_size);
    c.scales = j.value("scales", c.scales);
    c.grouping = j.value("grouping", c.grouping);
    c.ball_radius_m = j.value("ball_radius_m", c.ball_radius_m);
    c.mask_ratio = j.value("mask_ratio", c.mask_ratio);
    c.block_mask_share = j.value("block_mask_share", c.block_mask_share);
    c.embedding = j.value("embedding", c.embedding);
    c.integrator = j.value("integrator", c.integrator);
    c.embed_dim = j.value("embed_dim", c.embed_dim);
    c.width = j.value("width", c.width);
    c.heads = j.value("heads", c.heads);
    c.encoder_depth = j.value("encoder_depth", c.encoder_depth);
    c.decoder_depth = j.value("decoder_depth", c.decoder_depth);
    c.mlp_ratio = j.value("mlp_ratio", c.mlp_ratio);
    c.pooling = j.value("pooling", c.pooling);
    c.centres = j.value("centres", c.centres);
    c.levels = j.value("levels", c.levels);
    c.solve_levels = j.value("solve_levels", c.solve_levels);
    c.mask_uncovered = j.value("mask_uncovered", c.mask_uncovered);
    c.soft_radius = j.value("soft_radius", c.soft_radius);
    c.pos_frequencies = j.value("pos_frequencies", c.pos_frequencies);
    c.block_size_m = j.value("block_size_m", c.block_size_m);
    c.scale_m = j.value("scale_m", c.scale_m);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("model config has a field of the wrong type: ") +
                                e.what());
  }
  c.Validate();
  return c;
}

void ModelConfig::Validate() const {
  auto fail = [](const std::string& why) { throw std::invalid_argument("model config: " + why); };
  if (grouping != "knn" && grouping != "msfps" && grouping != "ball" && grouping != "soft")
    fail("grouping must be knn, msfps, ball or soft");
  if (grouping == "soft" && (centres != "anchored" || embedding != "re" || !(soft_radius > 0)))
    fail("soft grouping needs anchored centres, the re embedding and a positive soft_radius");
  if (!(ball_radius_m > 0)) fail("ball_radius_m must be positive");
  if (embedding != "pe" && embedding != "fe" && embedding != "re")
    fail("embedding must be pe, fe or re");
  if (integrator != "smlp" && integrator != "transformer")
    fail("integrator must be smlp or transformer");
  if (pooling != "max" && pooling != "mean" && pooling != "max+mean")
    fail("pooling must be max, mean or max+mean");
  if (centres != "own" && centres != "anchored") fail("centres must be own or anchored");
  if (levels < 1 || levels > 5) fail("levels must be 1 to 5");
  if (levels > 1 && grouping != "soft") fail("levels > 1 need soft grouping");
  if (solve_levels < 0 || solve_levels > levels) fail("solve_levels must be 0 (all) to levels");
  if (mask_uncovered && (grouping != "soft" || integrator != "transformer"))
    fail("mask_uncovered needs soft grouping and the transformer integrator");
  if (groups < 2 || group_size < 2 || input_points < groups || input_points < group_size) {
    fail("need groups >= 2, group_size >= 2 and input_points >= both");
  }
  // A config file sizes every batch and FPS run: bounds no useful network comes near.
  if (input_points > 65536 || groups > 4096 || group_size > 1024)
    fail("need input_points <= 65536, groups <= 4096 and group_size <= 1024");
  if (width < 8 || heads < 1 || width % heads != 0) fail("width must be a multiple of heads");
  if (encoder_depth < 1 || decoder_depth < 1 || embed_dim < 8 || mlp_ratio <= 0)
    fail("sizes must be positive");
  if (!(mask_ratio > 0 && mask_ratio < 1)) fail("mask_ratio must be in (0, 1)");
  if (!(block_size_m > 0 && scale_m > 0)) fail("block size and scale must be positive");
}

}  // namespace lprnet::model
