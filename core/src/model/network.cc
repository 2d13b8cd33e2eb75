#include "network.h"

#include <stdexcept>

namespace lprnet::model::detail {

namespace F = torch::nn::functional;

Batch ToBatch(const std::vector<patch::PatchSet>& sets) {
  if (sets.empty()) throw std::invalid_argument("empty batch");
  const auto g = static_cast<int64_t>(sets[0].groups), k = static_cast<int64_t>(sets[0].group_size);
  const auto b = static_cast<int64_t>(sets.size());
  torch::Tensor centres = torch::empty({b, g, 3});
  torch::Tensor relative = torch::empty({b, g, k, 3});
  const bool soft = !sets[0].weight.empty();
  torch::Tensor weight = soft ? torch::empty({b, g, k}) : torch::Tensor();
  auto c = centres.accessor<float, 3>();
  auto r = relative.accessor<float, 4>();
  for (int64_t i = 0; i < b; ++i) {
    const auto& s = sets[static_cast<std::size_t>(i)];
    if (static_cast<int64_t>(s.groups) != g || static_cast<int64_t>(s.group_size) != k) {
      throw std::invalid_argument("patch sets in one batch must have the same shape (" +
                                  std::to_string(s.groups) + " x " + std::to_string(s.group_size) +
                                  " against " + std::to_string(g) + " x " + std::to_string(k) +
                                  ")");
    }
    if (soft != !s.weight.empty())
      throw std::invalid_argument("soft and plain patch sets cannot share a batch");
    if (soft) {
      std::copy(s.weight.begin(), s.weight.end(), weight.data_ptr<float>() + i * g * k);
    }
    for (int64_t j = 0; j < g; ++j) {
      for (int d = 0; d < 3; ++d) c[i][j][d] = s.centres[static_cast<std::size_t>(j)][d];
      for (int64_t q = 0; q < k; ++q) {
        for (int d = 0; d < 3; ++d)
          r[i][j][q][d] = s.relative[static_cast<std::size_t>(j * k + q)][d];
      }
    }
  }
  return {centres, relative, weight, torch::Tensor()};
}

Batch MoveBatch(const Batch& batch, const torch::Tensor& rotation,
                const torch::Tensor& translation) {
  // x' = R x (+ t for centres); R is (B, 3, 3).
  Batch out;
  out.centres = torch::einsum("bij,bgj->bgi", {rotation, batch.centres}) + translation.unsqueeze(1);
  out.relative = torch::einsum("bij,bgkj->bgki", {rotation, batch.relative});
  out.weight = batch.weight;
  out.ignored = batch.ignored;  // a motion changes no token's membership
  return out;
}

Batch Cat(const std::vector<Batch>& parts) {
  std::vector<torch::Tensor> c, r, w, ig;
  for (const auto& p : parts) {
    c.push_back(p.centres);
    r.push_back(p.relative);
    if (p.weight.defined()) w.push_back(p.weight);
    if (p.ignored.defined()) ig.push_back(p.ignored);
  }
  if (!w.empty() && w.size() != parts.size())
    throw std::invalid_argument("soft and plain patch batches cannot be joined");
  if (!ig.empty() && ig.size() != parts.size())
    throw std::invalid_argument("batches with and without ignored tokens cannot be joined");
  auto joined = [](const std::vector<torch::Tensor>& v) {
    return v.empty() ? torch::Tensor() : torch::cat(v, 0);
  };
  return {torch::cat(c, 0), torch::cat(r, 0), joined(w), joined(ig)};
}

torch::Tensor Se3Exp(const torch::Tensor& twist) {
  const auto b = twist.size(0);
  const torch::Tensor w = twist.slice(1, 0, 3), v = twist.slice(1, 3, 6);
  const torch::Tensor theta2 = (w * w).sum(1, true).unsqueeze(2);  // (B, 1, 1)
  const torch::Tensor theta = torch::sqrt(theta2 + 1e-12);
  const torch::Tensor small = theta2 < 1e-6;
  // Series where the closed forms lose precision (or divide by zero).
  const torch::Tensor a = torch::where(small, 1 - theta2 / 6, torch::sin(theta) / theta);
  const torch::Tensor bb =
      torch::where(small, 0.5 - theta2 / 24, (1 - torch::cos(theta)) / theta2.clamp_min(1e-12));
  const torch::Tensor cc =
      torch::where(small, 1.0 / 6 - theta2 / 120,
                   (theta - torch::sin(theta)) / (theta2 * theta).clamp_min(1e-18));
  const torch::Tensor zero = torch::zeros({b}, twist.options());
  const torch::Tensor hat =
      torch::stack({zero, -w.select(1, 2), w.select(1, 1), w.select(1, 2), zero, -w.select(1, 0),
                    -w.select(1, 1), w.select(1, 0), zero},
                   1)
          .view({b, 3, 3});
  const torch::Tensor hat2 = torch::bmm(hat, hat);
  const torch::Tensor eye = torch::eye(3, twist.options()).unsqueeze(0).expand({b, 3, 3});
  const torch::Tensor r = eye + a * hat + bb * hat2;
  const torch::Tensor vmat = eye + bb * hat + cc * hat2;
  const torch::Tensor t = torch::bmm(vmat, v.unsqueeze(2));
  const torch::Tensor bottom =
      torch::tensor({0.0f, 0.0f, 0.0f, 1.0f}, twist.options()).view({1, 1, 4}).expand({b, 1, 4});
  return torch::cat({torch::cat({r, t}, 2), bottom}, 1);
}

torch::Tensor ChamferL2(const torch::Tensor& predicted, const torch::Tensor& truth) {
  // Squared distances (M, k, k) between every predicted and every true point of each patch.
  const torch::Tensor d = (predicted.unsqueeze(2) - truth.unsqueeze(1)).pow(2).sum(-1);
  const torch::Tensor forward = std::get<0>(d.min(2)).mean(1);
  const torch::Tensor backward = std::get<0>(d.min(1)).mean(1);
  return (forward + backward).mean();
}

BlockImpl::BlockImpl(int width, int heads, double mlp_ratio) {
  const auto hidden = static_cast<int64_t>(width * mlp_ratio);
  norm1 = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  norm2 = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  attention = register_module("attention", torch::nn::MultiheadAttention(width, heads));
  fc1 = register_module("fc1", torch::nn::Linear(width, hidden));
  fc2 = register_module("fc2", torch::nn::Linear(hidden, width));
}

torch::Tensor BlockImpl::forward(const torch::Tensor& x, const torch::Tensor& ignored) {
  const torch::Tensor h = norm1(x).transpose(0, 1);  // MultiheadAttention wants (L, B, W)
  const torch::Tensor a = std::get<0>(attention(h, h, h, ignored, false)).transpose(0, 1);
  const torch::Tensor y = x + a;
  return y + fc2(torch::gelu(fc1(norm2(y))));
}

LprNetImpl::LprNetImpl(const ModelConfig& c) : config(c) {
  c.Validate();
  const int w = c.width, e = c.embed_dim, k = c.group_size;
  auto mlp = [](int in, int hidden, int out) {
    return torch::nn::Sequential(torch::nn::Linear(in, hidden), torch::nn::GELU(),
                                 torch::nn::Linear(hidden, out));
  };
  const int pos_in = 3 + 6 * c.pos_frequencies;
  pos_embed = register_module("pos_embed", mlp(pos_in, 128, w));
  decoder_pos = register_module("decoder_pos", mlp(3, 128, w));
  if (c.embedding == "pe") {
    flat_mlp = register_module("flat_mlp", mlp(3 * k + 3, e, w));
  } else {
    // PointNet without T-net (orientation must survive). RE adds skip connections: the first
    // layers' features and the patch's global feature are concatenated before the last layers
    // (as in Point-MAE's mini-PointNet), so low-level geometry reaches the token.
    // Layer sizes scale with the embedding: for the paper's 512 they are Point-MAE's
    // (3-128-256, then 512-512 after the concatenation).
    const int h1 = e / 4, h2 = e / 2;
    pn1 = register_module("pn1", torch::nn::Linear(3, h1));
    pn2 = register_module("pn2", torch::nn::Linear(h1, h2));
    pn3 = register_module("pn3", torch::nn::Linear(c.embedding == "re" ? h1 + 2 * h2 : h2, e));
    pn4 = register_module("pn4", torch::nn::Linear(e, e));
    project = register_module("project", torch::nn::Linear(e, w));
  }
  encoder = register_module("encoder", torch::nn::ModuleList());
  if (c.integrator == "transformer") {
    for (int i = 0; i < c.encoder_depth; ++i) encoder->push_back(Block(w, c.heads, c.mlp_ratio));
  } else {
    // FMR / PointNetLK style: a shared MLP per token, pooled later.
    smlp = register_module("smlp", mlp(w, static_cast<int>(w * c.mlp_ratio), w));
  }
  encoder_norm =
      register_module("encoder_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({w})));
  decoder = register_module("decoder", torch::nn::ModuleList());
  for (int i = 0; i < c.decoder_depth; ++i) decoder->push_back(Block(w, c.heads, c.mlp_ratio));
  decoder_norm =
      register_module("decoder_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({w})));
  head = register_module("head", torch::nn::Linear(w, 3 * k));
  mask_token = register_parameter("mask_token", torch::randn({1, 1, w}) * 0.02);
}

std::pair<torch::Tensor, torch::Tensor> LprNetImpl::Embed(const Batch& batch) {
  const auto b = batch.relative.size(0), g = batch.relative.size(1), k = batch.relative.size(2);
  if (config.embedding == "pe") {
    const torch::Tensor flat =
        torch::cat({batch.relative.reshape({b, g, k * 3}), batch.centres}, 2);
    return {flat_mlp->forward(flat), torch::zeros({b, g, config.width})};
  }
  const bool re = config.embedding == "re";
  // fe sees absolute coordinates (rotation and translation mixed); re sees relative ones and
  // gets the centre through the separate position embedding (Eq. 1: FE + PE).
  const torch::Tensor x = re ? batch.relative : batch.relative + batch.centres.unsqueeze(2);
  const torch::Tensor f1 = torch::gelu(pn1(x));   // (B, G, k, 64)
  const torch::Tensor f2 = torch::gelu(pn2(f1));  // (B, G, k, 128)
  // Soft patches pool by a weighted mean with one weight of prior at zero: a member fading out
  // at the radius fades out of the token, so the token is continuous in the pose (max pooling
  // and member counts would jump). Plain patches pool by max (PointNet, Point-MAE).
  const bool soft = batch.weight.defined();
  const torch::Tensor w = soft ? batch.weight.unsqueeze(3) : torch::Tensor();
  auto pool = [&](const torch::Tensor& f, bool keep) {
    if (soft) return (f * w).sum(2, keep) / (w.sum(2, keep) + 1.0);
    return std::get<0>(f.max(2, keep));
  };
  torch::Tensor token;  // (B, G, E)
  if (re && !torch::GradMode::is_enabled()) {
    // Inference (the solve's hundreds of passes per tile) computes the same function with
    // fewer products: pn3's columns that see the patch's global feature act once per patch
    // instead of once per member, and for the weighted mean pool the linear pn4 acts after
    // pooling (sum w (W a + b) / (sum w + 1) = W pooled(a) + b sum w / (sum w + 1)): for soft
    // patches at the small preset 2.7 times fewer multiply-adds per member. Training keeps the
    // plain order, so its runs stay bit for bit what they were.
    const int64_t h1 = f1.size(3), h2 = f2.size(3);
    const torch::Tensor w3 = pn3->weight;
    const torch::Tensor members = F::linear(torch::cat({f1, f2}, 3), w3.slice(1, 0, h1 + h2));
    const torch::Tensor global = F::linear(pool(f2, true), w3.slice(1, h1 + h2), pn3->bias);
    const torch::Tensor a = torch::gelu(members + global);
    if (soft) {
      const torch::Tensor wsum = w.sum(2);
      token = F::linear(pool(a, false), pn4->weight) + pn4->bias * (wsum / (wsum + 1.0));
    } else {
      token = pool(pn4(a), false);
    }
  } else {
    const torch::Tensor h =
        re ? torch::cat({f1, f2, pool(f2, true).expand({b, g, k, f2.size(3)})}, 3) : f2;
    token = pool(pn4(torch::gelu(pn3(h))), false);
  }
  const torch::Tensor pos =
      re ? pos_embed->forward(PositionInput(batch.centres)) : torch::zeros({b, g, config.width});
  return {project(token), pos};
}

torch::Tensor LprNetImpl::PositionInput(const torch::Tensor& centres) const {
  if (config.pos_frequencies <= 0) return centres;
  // Octaves from one cycle per network unit upwards: a shift changes these features faster
  // than the raw coordinates, which sharpens the feature's response to translation.
  std::vector<torch::Tensor> parts = {centres};
  for (int f = 0; f < config.pos_frequencies; ++f) {
    const torch::Tensor a = centres * (2.0 * M_PI * std::pow(2.0, f));
    parts.push_back(torch::sin(a));
    parts.push_back(torch::cos(a));
  }
  return torch::cat(parts, -1);
}

torch::Tensor LprNetImpl::Encode(const torch::Tensor& tokens, const torch::Tensor& pos,
                                 const torch::Tensor& ignored) {
  torch::Tensor x = tokens;
  if (config.integrator == "transformer") {
    // A row that would ignore every key attends to all of them (softmax over nothing).
    torch::Tensor keys = ignored;
    if (keys.defined()) keys = keys.logical_and(keys.logical_not().any(1, true));
    // Point-MAE adds the position embedding at every block's input.
    for (const auto& block : *encoder) x = block->as<Block>()->forward(x + pos, keys);
  } else {
    x = smlp->forward(x + pos);
  }
  return encoder_norm(x);
}

torch::Tensor LprNetImpl::Tokens(const Batch& batch) {
  const auto [tokens, pos] = Embed(batch);
  return Encode(tokens, pos, batch.ignored);
}

torch::Tensor LprNetImpl::Feature(const Batch& batch) {
  const torch::Tensor x = Tokens(batch);
  // Max pooling is what PointNetLK / FMR use and ignores extra tokens; the mean reacts smoothly
  // to small motions, which the finite-difference Jacobian of IC-LK needs. Both are kept.
  if (config.pooling == "max") return std::get<0>(x.max(1));
  if (config.pooling == "mean") return x.mean(1);
  return torch::cat({std::get<0>(x.max(1)), x.mean(1)}, 1);
}

torch::Tensor LprNetImpl::MaeLoss(const Batch& batch, const torch::Tensor& mask) {
  const auto b = batch.relative.size(0), g = batch.relative.size(1), k = batch.relative.size(2);
  const auto w = static_cast<int64_t>(config.width);
  const auto masked_count = mask[0].sum().item<int64_t>();
  const auto visible_count = g - masked_count;
  // Stable sort puts visible (false) first, then masked; indices per row.
  const torch::Tensor order = std::get<1>(mask.to(torch::kInt).sort(1, /*stable=*/true));
  const torch::Tensor vis = order.slice(1, 0, visible_count);
  const torch::Tensor hid = order.slice(1, visible_count, g);
  auto gather = [&](const torch::Tensor& t, const torch::Tensor& idx) {
    std::vector<int64_t> shape = {b, idx.size(1)};
    for (int64_t d = 2; d < t.dim(); ++d) shape.push_back(t.size(d));
    torch::Tensor i = idx;
    for (int64_t d = 2; d < t.dim(); ++d) i = i.unsqueeze(-1);
    return t.gather(1, i.expand(shape));
  };
  const auto [tokens, pos] = Embed(batch);
  // Only visible tokens enter the encoder (no leak of masked positions).
  const torch::Tensor encoded = Encode(gather(tokens, vis), gather(pos, vis));
  const torch::Tensor full = torch::cat({encoded, mask_token.expand({b, masked_count, w})}, 1);
  const torch::Tensor centres =
      torch::cat({gather(batch.centres, vis), gather(batch.centres, hid)}, 1);
  torch::Tensor x = full;
  const torch::Tensor dpos = decoder_pos->forward(centres);
  for (const auto& block : *decoder) x = block->as<Block>()->forward(x + dpos);
  x = decoder_norm(x).slice(1, visible_count, g);
  const torch::Tensor predicted = head(x).reshape({b * masked_count, k, 3});
  const torch::Tensor truth = gather(batch.relative, hid).reshape({b * masked_count, k, 3});
  return ChamferL2(predicted, truth);
}

}  // namespace lprnet::model::detail
