// Network and patching speed: FPS on 1 M points, forward ms for 64 / 128 / 256 patches and the
// training step at batch 4, for both presets. Run: build/tests/bench/lprnet_model_bench
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <random>

#include "lprnet/model/model.h"
#include "lprnet/patch/patch.h"
#include "model_impl.h"
#include "network.h"

namespace {

using namespace lprnet;

patch::Points RandomPoints(std::size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  patch::Points p(n);
  for (auto& q : p) q = Eigen::Vector3f(u(rng), u(rng), 0.2f * u(rng));
  return p;
}

void BM_Fps(benchmark::State& state) {
  const patch::Points p = RandomPoints(static_cast<std::size_t>(state.range(0)), 1);
  for (auto _ : state)
    benchmark::DoNotOptimize(
        patch::FarthestPointSample(p, static_cast<std::size_t>(state.range(1))));
  state.SetLabel(std::to_string(state.range(0)) + " points -> " + std::to_string(state.range(1)));
}
BENCHMARK(BM_Fps)
    ->Args({1'000'000, 64})
    ->Args({1'000'000, 256})
    ->Args({20'000, 1024})
    ->Args({17'000, 9'216})  // a 60 m tile's soft pool (issue 12)
    ->Unit(benchmark::kMillisecond);

void BM_Group(benchmark::State& state) {
  const model::ModelConfig c = model::ModelConfig::Preset(state.range(0) ? "paper" : "small");
  const model::Model m = model::Model::Create(c, 1);
  const patch::Points p = RandomPoints(4000, 2);
  for (auto _ : state) benchmark::DoNotOptimize(patch::Group(p, m.Grouping()));
  state.SetLabel(c.preset + " grouping of a 4000-point block");
}
BENCHMARK(BM_Group)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Forward of one block with G patches, no gradient.
void BM_Forward(benchmark::State& state) {
  model::ModelConfig c = model::ModelConfig::Preset(state.range(0) ? "paper" : "small");
  c.groups = static_cast<int>(state.range(1));
  c.input_points = std::max(c.input_points, c.groups * 2);
  const model::Model m = model::Model::Create(c, 1);
  const patch::PatchSet block = patch::Group(RandomPoints(8000, 3), m.Grouping());
  for (auto _ : state) benchmark::DoNotOptimize(m.Features({block}));
  state.SetLabel(c.preset + ", " + std::to_string(c.groups) + " patches");
}
BENCHMARK(BM_Forward)->ArgsProduct({{0, 1}, {64, 128, 256}})->Unit(benchmark::kMillisecond);

// One MAE training step at batch 4: forward, backward, AdamW.
void BM_TrainStepMae(benchmark::State& state) {
  const model::ModelConfig c = model::ModelConfig::Preset(state.range(0) ? "paper" : "small");
  model::Model m = model::Model::Create(c, 1);
  auto& net = m.impl().net;
  net->train();
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(1e-3));
  std::vector<patch::PatchSet> blocks;
  for (int i = 0; i < 4; ++i)
    blocks.push_back(patch::Group(RandomPoints(4000, 10 + i), m.Grouping()));
  const model::detail::Batch batch = model::detail::ToBatch(blocks);
  torch::Tensor mask = torch::zeros({4, c.groups}, torch::kBool);
  for (int i = 0; i < 4; ++i) {
    for (int g = 0; g < static_cast<int>(c.groups * c.mask_ratio); ++g)
      mask[i][(g * 7 + i) % c.groups] = true;
  }
  for (auto _ : state) {
    opt.zero_grad();
    net->MaeLoss(batch, mask).backward();
    opt.step();
  }
  state.SetLabel(c.preset + ", batch 4, " + std::to_string(c.groups) + " patches");
}
BENCHMARK(BM_TrainStepMae)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
