// Training on real tiles: losses fall, the pose objective makes the feature pose-sensitive,
// checkpoints resume exactly, cancellation stops between micro-batches.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>

#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/train.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/solve/iclk.h"
#include "test_util.h"

namespace lprnet::model {
namespace {

TrainSettings Quick(const testing::TempDir& dir, const std::string& objective, long steps) {
  TrainSettings s;
  s.data = {testing::DataFile("lidar/autzen_trim.las"), testing::DataFile("cross_source/pc.las")};
  s.objective = objective;
  s.steps = steps;
  s.seed = 3;
  s.out = dir.File("model-" + objective);
  return s;
}

// A soft anchored model of two levels on one real tile.
TrainSettings QuickSoft(const testing::TempDir& dir, const std::string& objective, long steps) {
  TrainSettings s = Quick(dir, objective, steps);
  s.data = {testing::DataFile("lidar/warsaw_small.las")};
  s.centres = "anchored";
  s.grouping = "soft";
  s.levels = 2;
  s.group_size = 32;
  return s;
}

// Stated factors: within 25 steps the MAE loss halves and the pose losses drop by a fifth.
TEST(Train, LossFallsForEachObjective) {
  testing::TempDir dir;
  for (const auto& [objective, factor] :
       {std::pair{"mae", 0.5}, {"pose", 0.8}, {"mae+pose", 0.8}}) {
    const TrainResult r = Train(Quick(dir, objective, 25));
    EXPECT_EQ(r.steps, 25);
    EXPECT_GT(r.blocks, 50);
    EXPECT_LT(r.loss_last, factor * r.loss_first) << objective;
    const Model m = Model::Load(r.out);
    EXPECT_EQ(m.metadata().objective, objective);
    EXPECT_EQ(m.metadata().steps, 25);
  }
}

// The anchor objective (issue 12) trains anchored models: its contrast over drawn offsets
// starts near chance (ln 17 for 16 offsets) and falls (stated factor: 5 % within 40 steps on
// one block; longer runs in docs/BENCHMARKS.md); it refuses
// self-centred models and the pose objective refuses anchored ones.
TEST(Train, AnchorObjectiveTrainsAnAnchoredModel) {
  testing::TempDir dir;
  TrainSettings s = Quick(dir, "anchor", 40);
  s.data = {testing::DataFile("lidar/warsaw_small.las")};
  s.centres = "anchored";
  const TrainResult r = Train(s);
  EXPECT_LT(r.loss_first, 1.1 * std::log(17.0));
  EXPECT_LT(r.loss_last, 0.95 * r.loss_first);
  EXPECT_EQ(Model::Load(r.out).config().centres, "anchored");
  TrainSettings own = Quick(dir, "anchor", 1);
  EXPECT_THROW(Train(own), std::invalid_argument);
  TrainSettings pose = Quick(dir, "pose", 1);
  pose.centres = "anchored";
  EXPECT_THROW(Train(pose), std::invalid_argument);
}

// Soft anchored patches (issue 12) train with the anchor objective over drawn levels; the
// configuration round-trips, the probe runs at the finest level, and other objectives refuse.
TEST(Train, SoftPatchesTrainWithTheAnchorObjective) {
  testing::TempDir dir;
  const TrainSettings s = QuickSoft(dir, "anchor", 40);
  const TrainResult r = Train(s);
  EXPECT_LT(r.loss_first, 1.1 * std::log(17.0));
  EXPECT_LT(r.loss_last, 0.95 * r.loss_first);
  const Model m = Model::Load(r.out);
  EXPECT_EQ(m.config().grouping, "soft");
  EXPECT_EQ(m.config().levels, 2);
  EXPECT_EQ(m.config().group_size, 32);
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  preprocess::ToMetres(tile);
  const ProbeResult p = Probe(m, tile, 1);
  ASSERT_EQ(p.shift_m.size(), p.shift_mismatch.size());
  EXPECT_LT(p.shift_mismatch[p.shift_mismatch.size() / 2],
            std::max(p.shift_mismatch.front(), p.shift_mismatch.back()));
  TrainSettings mae = s;
  mae.objective = "mae+anchor";
  mae.out = dir.File("mae");
  EXPECT_THROW(Train(mae), std::invalid_argument);
  TrainSettings own = Quick(dir, "anchor", 1);
  own.grouping = "soft";
  EXPECT_THROW(Train(own), std::invalid_argument);  // soft patches need anchored centres
}

// The lk objective (issue 12) trains a soft model through the solver it serves: after 60
// steps on one real tile, IC-LK (all levels) on two independent views of that tile, the
// source misaligned by 3 deg / 1 m, ends nearer the truth than where it started and than an
// untrained model of the same shape does, over three seeds. Only soft models take it.
TEST(Train, LkObjectiveTrainsTheSolverItServes) {
  testing::TempDir dir;
  TrainSettings s = QuickSoft(dir, "lk", 60);
  s.lk_mask_attention = true;  // the shipped recipe (models/train_lk.sh)
  // Trained with the coverage the solver serves with.
  EXPECT_DOUBLE_EQ(s.lk_coverage, solve::IclkSettings().min_coverage);
  const TrainResult r = Train(s);
  EXPECT_LT(r.loss_last, 0.7 * r.loss_first);
  const Model trained = Model::Load(r.out);
  EXPECT_EQ(trained.metadata().objective, "lk");
  EXPECT_TRUE(trained.config().mask_uncovered);
  const Model fresh = Model::Create(trained.config(), 9);
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  preprocess::ToMetres(tile);
  double start = 0, after_trained = 0, after_fresh = 0;
  for (uint64_t seed : {11, 12, 13}) {
    std::mt19937_64 rng(seed);
    std::bernoulli_distribution keep(0.7);
    std::normal_distribution<double> noise(0, 0.03);
    cloud::PointCloud a, b;
    for (const auto& p : tile.xyz) {
      if (keep(rng)) a.xyz.push_back(p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      if (keep(rng)) b.xyz.push_back(p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
    }
    const double yaw = (seed % 2 ? 3.0 : -3.0) * M_PI / 180;
    const Eigen::Matrix4d motion = cloud::RigidAboutPivot(
        Eigen::Vector3d(0.1, -0.1, 1), yaw, cloud::Centroid(b), Eigen::Vector3d(0.8, -0.6, 0.1));
    cloud::TransformInPlace(b, motion);
    const Eigen::Matrix4d truth = motion.inverse();
    auto error = [&](const Eigen::Matrix4d& m) {
      return eval::TranslationErrorM(m, truth, cloud::Centroid(b)) +
             eval::RotationErrorDeg(m, truth) * M_PI / 180 * 16;  // 16 m: half the tile
    };
    start += error(Eigen::Matrix4d::Identity());
    after_trained += error(solve::RegisterIclk(trained, b, a).transform);
    after_fresh += error(solve::RegisterIclk(fresh, b, a).transform);
  }
  // Measured: start 5.5, trained 1.0, untrained 2.5 (metres, summed over the seeds).
  EXPECT_LT(after_trained, 0.3 * start) << after_fresh;
  EXPECT_LT(after_trained, 0.6 * after_fresh) << start;
  TrainSettings knn = s;
  knn.grouping = "knn";
  knn.out = dir.File("knn");
  EXPECT_THROW(Train(knn), std::invalid_argument);
  TrainSettings reach = s;
  reach.lk_reach = -1;
  EXPECT_THROW(Train(reach), std::invalid_argument);
  TrainSettings coverage = s;
  coverage.lk_coverage = -1;
  EXPECT_THROW(Train(coverage), std::invalid_argument);
  TrainSettings share = s;
  share.lk_surface_share = -1;
  EXPECT_THROW(Train(share), std::invalid_argument);
  // Offsets far beyond the patches leave some items covering no token: they take no step
  // (measured: a singular solve stopped training before).
  TrainSettings far = s;
  far.lk_reach = 10;
  far.lk_coverage = 0.9;
  far.steps = 8;
  far.out = dir.File("far");
  EXPECT_NO_THROW(Train(far));
  TrainSettings whole = s;
  whole.lk_coverage = 1;
  EXPECT_THROW(Train(whole), std::invalid_argument);
  TrainSettings uncovered = s;  // attention masking needs a coverage, a fresh model and lk
  uncovered.lk_coverage = 0;
  EXPECT_THROW(Train(uncovered), std::invalid_argument);
  uncovered = s;
  uncovered.init = r.out;
  EXPECT_THROW(Train(uncovered), std::invalid_argument);
  uncovered.lk_mask_attention = false;  // fine-tuning it: the model says so, with a coverage
  uncovered.lk_coverage = 0;
  EXPECT_THROW(Train(uncovered), std::invalid_argument);
  uncovered = s;
  uncovered.objective = "anchor";
  EXPECT_THROW(Train(uncovered), std::invalid_argument);
  TrainSettings unrolled = s;
  unrolled.unroll_steps = 1000;
  EXPECT_THROW(Train(unrolled), std::invalid_argument);
}

// A fine-tune continues its model's recipe unless told otherwise: the embedded default is an
// lk model, and the pose objective (the fresh default) cannot train it.
TEST(Train, AFineTuneContinuesItsModelsRecipe) {
  testing::TempDir dir;
  TrainSettings fresh = QuickSoft(dir, "lk", 1);
  fresh.unroll_steps = 2;
  fresh.lk_surface_share = 0.5;
  const TrainResult r = Train(fresh);
  const ModelMetadata recorded = Model::Load(r.out).metadata();
  EXPECT_EQ(recorded.unroll_steps, 2);
  EXPECT_DOUBLE_EQ(recorded.lk_surface_share, 0.5);
  EXPECT_DOUBLE_EQ(recorded.lk_surface_reference_m, 0.5);  // a fresh model's: as served
  EXPECT_DOUBLE_EQ(recorded.view_noise_m, 0.03);           // the views of before
  EXPECT_DOUBLE_EQ(recorded.view_occlusion_max, 0.2);
  EXPECT_DOUBLE_EQ(recorded.lk_reach, 1.0);
  EXPECT_DOUBLE_EQ(recorded.lk_robust_scale, -1);  // least squares

  TrainSettings tune;
  tune.data = fresh.data;
  tune.steps = 1;
  tune.init = r.out;
  tune.out = dir.File("tuned");
  // A fine-tune starts at a tenth of a fresh model's learning rate unless one is named.
  double first_rate = 0;
  tune.progress = [&](const TrainProgress& p) {
    if (first_rate == 0) first_rate = p.learning_rate;
  };
  const TrainResult t = Train(tune);
  EXPECT_DOUBLE_EQ(first_rate, 1e-4);
  tune.progress = nullptr;
  EXPECT_EQ(t.objective, "lk");
  const ModelMetadata continued = Model::Load(t.out).metadata();
  EXPECT_EQ(continued.objective, "lk");
  EXPECT_EQ(continued.unroll_steps, 2);
  EXPECT_DOUBLE_EQ(continued.lk_surface_share, 0.5);
  EXPECT_DOUBLE_EQ(continued.lk_surface_reference_m, 0.5);

  tune.unroll_steps = 1;  // what is named wins
  tune.lk_surface_share = 0.25;
  tune.lk_surface_reference_m = 0;  // the whole LiDAR view: nothing recorded
  tune.view_noise_m = 0.1;
  tune.view_occlusion_max = 0.5;
  tune.lk_reach = 0.5;
  tune.lk_robust_scale = 1.5;
  tune.out = dir.File("named");
  const ModelMetadata named = Model::Load(Train(tune).out).metadata();
  EXPECT_EQ(named.unroll_steps, 1);
  EXPECT_DOUBLE_EQ(named.lk_surface_share, 0.25);
  EXPECT_DOUBLE_EQ(named.lk_surface_reference_m, -1);
  EXPECT_DOUBLE_EQ(named.view_noise_m, 0.1);
  EXPECT_DOUBLE_EQ(named.view_occlusion_max, 0.5);
  EXPECT_DOUBLE_EQ(named.lk_reach, 0.5);
  EXPECT_DOUBLE_EQ(named.lk_robust_scale, 1.5);
  TrainSettings again = tune;  // a model that records none compared with the whole view
  again.init = tune.out;
  again.lk_surface_reference_m.reset();
  again.view_noise_m.reset();
  again.view_occlusion_max.reset();
  again.lk_reach.reset();
  again.lk_robust_scale.reset();
  again.out = dir.File("again");
  const ModelMetadata continued_again = Model::Load(Train(again).out).metadata();
  EXPECT_DOUBLE_EQ(continued_again.lk_surface_reference_m, -1);
  EXPECT_DOUBLE_EQ(continued_again.view_noise_m, 0.1);  // the init model's views, continued
  EXPECT_DOUBLE_EQ(continued_again.view_occlusion_max, 0.5);
  EXPECT_DOUBLE_EQ(continued_again.lk_reach, 0.5);
  EXPECT_DOUBLE_EQ(continued_again.lk_robust_scale, 1.5);
  // Weighted steps are other steps: least squares trains otherwise (a scale below one, so that
  // this barely trained model's even residuals have tokens beyond it).
  TrainSettings plain = again, weighted = again;
  plain.lk_robust_scale = 0;
  plain.out = dir.File("plain");
  weighted.lk_robust_scale = 0.3;
  weighted.out = dir.File("weighted");
  const TrainResult unweighted = Train(plain);
  EXPECT_DOUBLE_EQ(Model::Load(unweighted.out).metadata().lk_robust_scale, -1);
  EXPECT_NE(unweighted.loss_last, Train(weighted).loss_last);
  again.lk_robust_scale = -1;
  again.out = dir.File("negative");
  EXPECT_THROW(Train(again), std::invalid_argument);
  again.lk_robust_scale.reset();
  again.view_noise_m = 2;  // beyond any survey's noise
  again.out = dir.File("noisy");
  EXPECT_THROW(Train(again), std::invalid_argument);
  tune.objective = "pose";
  tune.out = dir.File("pose");
  EXPECT_THROW(Train(tune), std::invalid_argument);
  EXPECT_NE(ObjectiveMismatch(Model::Load(r.out).config(), "pose"), "");

  TrainSettings self = Quick(dir, "", 1);  // a fresh model without an objective: pose
  const TrainResult p = Train(self);
  EXPECT_EQ(p.objective, "pose");
  EXPECT_EQ(Model::Load(p.out).metadata().unroll_steps, 4);
  EXPECT_EQ(ObjectiveMismatch(Model::Load(p.out).config(), "pose"), "");
}

// The probe takes a soft model's pool from what the block has, as IC-LK does on a tile: a
// 4 096-point soft model probes a 3 000-point tile; a self-centred one needs a full input.
TEST(Train, TheProbeOfASoftModelTakesTheBlocksPoints) {
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  preprocess::ToMetres(tile);
  ASSERT_LT(tile.size(), 4096u);
  ModelConfig soft = ModelConfig::Preset("small");
  soft.centres = "anchored";
  soft.grouping = "soft";
  soft.input_points = 4096;
  soft.levels = 2;
  const ProbeResult p = Probe(Model::Create(soft, 1), tile, 1);
  EXPECT_EQ(p.shift_m.size(), p.shift_mismatch.size());
  EXPECT_GT(p.shift_mismatch.front(), 0);
  ModelConfig own = ModelConfig::Preset("small");
  own.input_points = 4096;
  EXPECT_THROW(Probe(Model::Create(own, 1), tile, 1), std::invalid_argument);
}

// The probe compares what the solve compares: tokens the moved view does not cover are left
// out. On these two view pairs of pc.las the shipped lk model's shift minimum sits at +0.25 m
// over every token and at zero over the covered ones (issue 12).
TEST(Train, TheProbeLeavesOutTheTokensTheSolveLeavesOut) {
  const Model m = Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../../lk/2");
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("cross_source/pc.las"));
  preprocess::ToMetres(tile);
  auto shift_minimum = [](const ProbeResult& p) {
    const auto i = std::min_element(p.shift_mismatch.begin(), p.shift_mismatch.end()) -
                   p.shift_mismatch.begin();
    return p.shift_m[static_cast<std::size_t>(i)];
  };
  for (uint64_t seed : {3, 8}) {
    EXPECT_DOUBLE_EQ(shift_minimum(Probe(m, tile, seed, 0.0, 0.0)), 0.25) << "seed " << seed;
    const ProbeResult masked = Probe(m, tile, seed, patch::kMinCoverage, 0.0);
    EXPECT_DOUBLE_EQ(shift_minimum(masked), 0.0) << "seed " << seed;
    const auto yaw = std::min_element(masked.mismatch.begin(), masked.mismatch.end());
    EXPECT_DOUBLE_EQ(masked.yaw_deg[static_cast<std::size_t>(yaw - masked.mismatch.begin())], 0.0);
  }
}

// The probe weighs the covered tokens' residuals as the solve's IRLS does: on this view pair of
// pc.las default/5's plain norm has its shift minimum at -0.25 m, the cost the solve lowers at
// zero (docs/BENCHMARKS.md, issue 12), with the yaw minimum at zero either way.
TEST(Train, TheProbeWeighsTokensAsTheSolveDoes) {
  const Model m = Model::Load(std::string(LPRNET_DEFAULT_MODEL) + "/../5");
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("cross_source/pc.las"));
  preprocess::ToMetres(tile);
  auto minimum = [](const std::vector<double>& at, const std::vector<double>& cost) {
    return at[static_cast<std::size_t>(std::min_element(cost.begin(), cost.end()) - cost.begin())];
  };
  const ProbeResult plain = Probe(m, tile, 5, patch::kMinCoverage, 0.0);
  const ProbeResult robust = Probe(m, tile, 5);
  EXPECT_EQ(plain.robust_scale, 0.0);
  EXPECT_EQ(robust.robust_scale, patch::kRobustScale);
  EXPECT_DOUBLE_EQ(minimum(plain.shift_m, plain.shift_mismatch), -0.25);
  EXPECT_DOUBLE_EQ(minimum(robust.shift_m, robust.shift_mismatch), 0.0);
  EXPECT_DOUBLE_EQ(minimum(plain.yaw_deg, plain.mismatch), 0.0);
  EXPECT_DOUBLE_EQ(minimum(robust.yaw_deg, robust.mismatch), 0.0);
  // And the cost rises more steeply about the truth: 1.80x at +-2 m against 1.63x.
  auto rise = [](const ProbeResult& p) {
    return (p.shift_mismatch.front() + p.shift_mismatch.back()) / (2 * p.shift_mismatch[8]);
  };
  EXPECT_GT(rise(robust), rise(plain) + 0.1);
}

TEST(Train, PoseTrainingPutsTheProbeMinimumAtZero) {
  testing::TempDir dir;
  const TrainResult r = Train(Quick(dir, "pose", 60));
  const Model m = Model::Load(r.out);
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/autzen_trim.las"));
  preprocess::ToMetres(tile);
  for (uint64_t seed : {1, 2, 3}) {
    const ProbeResult p = Probe(m, tile, seed);
    ASSERT_EQ(p.yaw_deg.size(), p.mismatch.size());
    auto argmin = [](const std::vector<double>& offsets, const std::vector<double>& v) {
      return offsets[static_cast<std::size_t>(std::min_element(v.begin(), v.end()) - v.begin())];
    };
    // Rotation: minimum exactly at zero, rising on both sides out to +-30 deg.
    for (const auto* curve : {&p.mismatch, &p.tilt_mismatch}) {
      EXPECT_DOUBLE_EQ(argmin(p.yaw_deg, *curve), 0.0) << "seed " << seed;
      const double centre = (*curve)[curve->size() / 2];
      EXPECT_GT(curve->front(), 1.8 * centre) << "seed " << seed;
      EXPECT_GT(curve->back(), 1.8 * centre) << "seed " << seed;
    }
    // Translation is the pooled feature's weak side (see docs/BENCHMARKS.md): the curve rises
    // towards +-2 m, but its minimum may sit up to 1.5 m off zero for some view pairs.
    EXPECT_LE(std::abs(argmin(p.shift_m, p.shift_mismatch)), 1.5) << "seed " << seed;
    const double low = *std::min_element(p.shift_mismatch.begin(), p.shift_mismatch.end());
    EXPECT_GT(std::max(p.shift_mismatch.front(), p.shift_mismatch.back()), 1.3 * low);
  }
}

TEST(Train, ResumeEqualsUninterrupted) {
  testing::TempDir dir;
  // warsaw_small is one block, so every step ends an epoch and writes a checkpoint.
  auto settings = [&](const std::string& out) {
    TrainSettings s;
    s.data = {testing::DataFile("lidar/warsaw_small.las")};
    s.objective = "mae+pose";
    s.steps = 4;
    s.batch = 2;
    s.seed = 9;
    s.out = dir.File(out);
    return s;
  };
  const TrainResult whole = Train(settings("whole"));

  std::atomic<bool> stop{false};
  TrainSettings first = settings("split");
  first.cancel = &stop;
  first.progress = [&](const TrainProgress& p) {
    if (p.step == 2) stop = true;
  };
  const TrainResult cut = Train(first);
  EXPECT_TRUE(cut.cancelled);
  EXPECT_EQ(cut.steps, 2);
  EXPECT_FALSE(std::filesystem::exists(dir.File("split")));  // no half-trained model
  TrainSettings second = settings("split");
  second.resume = true;
  const TrainResult rest = Train(second);
  EXPECT_FALSE(rest.cancelled);
  EXPECT_EQ(rest.loss_last, whole.loss_last);

  const Model a = Model::Load(dir.File("whole")), b = Model::Load(dir.File("split"));
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  const ProbeResult pa = Probe(a, tile), pb = Probe(b, tile);
  EXPECT_EQ(pa.mismatch, pb.mismatch);  // bit-exact weights give bit-exact features

  // A resume with other settings is refused rather than silently mixing runs.
  TrainSettings other = settings("other");
  other.cancel = &stop;
  stop = false;
  other.progress = [&](const TrainProgress& p) {
    if (p.step == 1) stop = true;
  };
  Train(other);
  TrainSettings mismatched = settings("other");
  mismatched.resume = true;
  mismatched.seed = 10;
  EXPECT_THROW(Train(mismatched), std::invalid_argument);
}

// A step over micro-batches is the step over the whole batch (gradients accumulate), and a
// cancellation inside a step stops it there: at batch 64 one step was ~11 s of no answer.
TEST(Train, MicroBatchesMakeTheSameStepAndCancellationStopsInsideIt) {
  testing::TempDir dir;
  auto settings = [&](const std::string& out, int micro, const char* objective) {
    TrainSettings s;
    s.data = {testing::DataFile("lidar/warsaw_small.las")};
    s.objective = objective;
    s.steps = 2;
    s.batch = 4;
    s.micro_batch = micro;
    s.seed = 9;
    s.out = dir.File(out);
    return s;
  };
  // The MAE loss compares directly; the pose loss goes through a float32 finite-difference
  // Jacobian and a linear solve, which turn the kernels' batch-size-dependent rounding into
  // ~2e-4 of the loss, so it is checked in the cancellation part below.
  const TrainResult whole = Train(settings("whole", 4, "mae"));
  const TrainResult split = Train(settings("split", 1, "mae"));
  EXPECT_NEAR(split.loss_first, whole.loss_first, 1e-5 * whole.loss_first);
  cloud::PointCloud tile = io::ReadCloud(testing::DataFile("lidar/warsaw_small.las"));
  const ProbeResult pw = Probe(Model::Load(whole.out), tile);
  const ProbeResult ps = Probe(Model::Load(split.out), tile);
  ASSERT_EQ(pw.mismatch.size(), ps.mismatch.size());
  for (std::size_t i = 0; i < pw.mismatch.size(); ++i)
    EXPECT_NEAR(ps.mismatch[i], pw.mismatch[i], 1e-3 * pw.mismatch[i] + 1e-6) << i;

  std::atomic<bool> stop{false};
  const TrainResult uninterrupted = Train(settings("plain", 1, "mae+pose"));
  TrainSettings cut = settings("cut", 1, "mae+pose");
  cut.cancel = &stop;
  int passes = 0;
  cut.micro_progress = [&](int done, int batch) {
    EXPECT_EQ(batch, 4);
    ++passes;
    if (done == 1) stop = true;
  };
  const TrainResult r = Train(cut);
  EXPECT_TRUE(r.cancelled);
  EXPECT_EQ(r.steps, 0);
  EXPECT_EQ(passes, 1);  // stopped after the first of four micro-batches
  EXPECT_FALSE(std::filesystem::exists(dir.File("cut")));
  // The unfinished step left no trace: resuming gives the uninterrupted run bit for bit.
  TrainSettings rest = settings("cut", 1, "mae+pose");
  rest.resume = true;
  EXPECT_EQ(Train(rest).loss_last, uninterrupted.loss_last);
}

TEST(Train, BadSettingsAreRefused) {
  testing::TempDir dir;
  TrainSettings s = Quick(dir, "mae", 1);
  s.objective = "reconstruct";
  EXPECT_THROW(Train(s), std::invalid_argument);
  s = Quick(dir, "mae", 1);
  s.data = {testing::DataFile("bunny/bun0.pcd")};  // 397 points: no block is big enough
  EXPECT_THROW(Train(s), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::model

namespace lprnet::model {
namespace {

// The Table V switches reach a fresh model's config; a wrong one is refused before training.
TEST(Train, AblationSwitchesShapeTheFreshModel) {
  testing::TempDir dir;
  TrainSettings s = Quick(dir, "mae", 1);
  s.grouping = "knn";
  s.embedding = "pe";
  s.integrator = "smlp";
  s.embed_dim = 32;
  Train(s);
  const ModelConfig c = Model::Load(s.out).config();
  EXPECT_EQ(c.grouping, "knn");
  EXPECT_EQ(c.embedding, "pe");
  EXPECT_EQ(c.integrator, "smlp");
  EXPECT_EQ(c.embed_dim, 32);
  s.integrator = "lstm";
  EXPECT_THROW(Train(s), std::invalid_argument);
  s.integrator = "smlp";
  s.embed_dim = 4;  // below any useful width
  EXPECT_THROW(Train(s), std::invalid_argument);
}

}  // namespace
}  // namespace lprnet::model
