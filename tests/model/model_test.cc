// The network: its SE(3) exponential, gradients, save / load, ablation variants.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <random>

#include "lprnet/io/atomic_file.h"
#include "lprnet/model/model.h"
#include "lprnet/patch/patch.h"
#include "model_impl.h"
#include "network.h"
#include "test_util.h"

namespace lprnet::model {
namespace {

TEST(Network, Se3ExpMatchesEigenAndIsSmoothAtZero) {
  torch::Tensor xi = torch::tensor({{0.3f, -0.2f, 0.1f, 1.0f, 2.0f, -0.5f},
                                    {0.0f, 0.0f, 0.0f, 0.1f, 0.0f, 0.0f},
                                    {1e-5f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f}});
  const torch::Tensor g = detail::Se3Exp(xi);
  const Eigen::Vector3d w(0.3, -0.2, 0.1);
  const Eigen::Matrix3d r = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(g[0][i][j].item<double>(), r(i, j), 1e-5);
  }
  EXPECT_NEAR(g[1][0][3].item<double>(), 0.1, 1e-7);
  EXPECT_NEAR(g[2][1][2].item<double>(), -1e-5, 1e-9);
  // Gradient at exactly zero is finite.
  torch::Tensor z = torch::zeros({1, 6}, torch::requires_grad());
  detail::Se3Exp(z).sum().backward();
  EXPECT_TRUE(torch::isfinite(z.grad()).all().item<bool>());
}

patch::PatchSet SomeBlock(const Model& m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  patch::Points p;
  for (int i = 0; i < 1500; ++i)
    p.emplace_back(u(rng), u(rng), 0.1f * u(rng) + (u(rng) > 0.8f ? 0.3f : 0.0f));
  return patch::Group(p, m.Grouping());
}

TEST(Network, EveryParameterGetsAGradient) {
  Model m = Model::Create(ModelConfig::Preset("small"), 3);
  auto& net = m.impl().net;
  net->train();
  const detail::Batch batch = detail::ToBatch({SomeBlock(m, 1), SomeBlock(m, 2)});
  torch::Tensor mask = torch::zeros({2, m.config().groups}, torch::kBool);
  for (int i = 0; i < 2; ++i) {
    for (int g = 0; g < 19; ++g) mask[i][(g * 5 + i) % m.config().groups] = true;
  }
  const torch::Tensor loss = net->MaeLoss(batch, mask) + net->Feature(batch).pow(2).mean();
  loss.backward();
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
  }
}

// Inference reorders the embedding's products (pn3's global columns once per patch, pn4 after a
// weighted mean pool); it must compute what training computes, for plain and soft patches.
TEST(Network, InferenceEmbedsAsTrainingDoes) {
  for (const char* grouping : {"knn", "soft"}) {
    ModelConfig c = ModelConfig::Preset("small");
    c.grouping = grouping;
    if (c.grouping == "soft") c.centres = "anchored";
    Model m = Model::Create(c, 5);
    auto& net = m.impl().net;
    net->eval();
    std::mt19937_64 rng(6);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    patch::Points pool;
    for (int i = 0; i < 1500; ++i) pool.emplace_back(u(rng), u(rng), 0.1f * u(rng));
    const patch::PatchSet block =
        c.grouping == "soft"
            ? patch::SoftGroup(pool,
                               patch::FpsCentres(pool, static_cast<std::size_t>(m.config().groups)),
                               m.Grouping().group_size, 0.2f)
            : patch::Group(pool, m.Grouping());
    const detail::Batch batch = detail::ToBatch({block, block});
    const torch::Tensor trained = net->Tokens(batch).detach();
    torch::Tensor served;
    {
      torch::NoGradGuard no_grad;
      served = net->Tokens(batch);
    }
    ASSERT_TRUE(trained.requires_grad() == false && served.sizes() == trained.sizes());
    const double scale = trained.abs().max().item<double>();
    EXPECT_GT(scale, 0) << grouping;
    EXPECT_LT((served - trained).abs().max().item<double>(), 1e-5 * scale) << grouping;
  }
}

TEST(Network, AblationVariantsRun) {
  for (const char* grouping : {"knn", "msfps"}) {
    for (const char* embedding : {"pe", "fe", "re"}) {
      for (const char* integrator : {"smlp", "transformer"}) {
        ModelConfig c = ModelConfig::Preset("small");
        c.grouping = grouping;
        c.embedding = embedding;
        c.integrator = integrator;
        const Model m = Model::Create(c, 1);
        const auto f = m.Features({SomeBlock(m, 4)});
        ASSERT_EQ(f.size(), 1u);
        EXPECT_EQ(static_cast<std::size_t>(f[0].size()), m.FeatureSize());
        EXPECT_TRUE(f[0].allFinite()) << grouping << "/" << embedding << "/" << integrator;
      }
    }
  }
  ModelConfig bad = ModelConfig::Preset("small");
  bad.heads = 5;
  EXPECT_THROW(Model::Create(bad, 1), std::invalid_argument);
}

TEST(Network, PaperPresetHasThePaperSizes) {
  const ModelConfig c = ModelConfig::Preset("paper");
  EXPECT_EQ(c.width, 384);
  EXPECT_EQ(c.heads, 6);
  EXPECT_EQ(c.encoder_depth, 8);
  EXPECT_EQ(c.decoder_depth, 4);
  EXPECT_EQ(c.embed_dim, 512);
  EXPECT_DOUBLE_EQ(c.mask_ratio, 0.6);
  EXPECT_EQ(ModelConfig::FromJson(c.ToJson()).ToJson(), c.ToJson());
  EXPECT_THROW(ModelConfig::FromJson("{\"grouping\": \"voxels\"}"), std::invalid_argument);
  EXPECT_THROW(ModelConfig::FromJson("{\"input_points\": 100000000}"), std::invalid_argument);
  EXPECT_THROW(ModelConfig::FromJson("{\"levels\": 2}"), std::invalid_argument);        // not soft
  EXPECT_THROW(ModelConfig::FromJson("{\"solve_levels\": 2}"), std::invalid_argument);  // > levels
}

// mask_uncovered models: a token left out of attention reaches no other token, exactly; the
// same token attended to does.
TEST(Network, IgnoredTokensReachNoOtherToken) {
  ModelConfig c = ModelConfig::Preset("small");
  c.centres = "anchored";
  c.grouping = "soft";
  c.groups = 16;
  c.group_size = 16;
  c.mask_uncovered = true;
  const Model m = Model::Create(c, 4);
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  patch::Points pool;
  for (int i = 0; i < 800; ++i) pool.emplace_back(u(rng), u(rng), 0.1f * u(rng));
  const auto centres = patch::FpsCentres(pool, 16);
  const patch::PatchSet a = patch::SoftGroup(pool, centres, 16, 0.4f);
  patch::PatchSet b = a;  // token 0's content changed
  for (std::size_t k = 0; k < 16; ++k) b.relative[k] += Eigen::Vector3f(0.2f, -0.1f, 0.3f);
  std::vector<uint8_t> ignored(16, 0);
  ignored[0] = 1;
  const auto masked = m.TokenFeatures({a, b}, ignored);
  const auto open = m.TokenFeatures({a, b});
  const auto width = masked[0].size() / 16;
  const auto rest = masked[0].size() - width;
  // Equal but for the batch's rounding (rows of one GEMM may sum in another order).
  const float change = (open[0].tail(rest) - open[1].tail(rest)).norm();
  EXPECT_LT((masked[0].tail(rest) - masked[1].tail(rest)).norm(), 1e-5f * masked[0].norm());
  EXPECT_GT(change, 1e-4f * open[0].norm());
  EXPECT_GT((masked[0].head(width) - masked[1].head(width)).norm(), 0.0f);  // its own token
  // Every token ignored: all attend (no softmax over nothing).
  EXPECT_TRUE(m.TokenFeatures({a}, std::vector<uint8_t>(16, 1))[0].allFinite());
  EXPECT_THROW(m.TokenFeatures({a}, std::vector<uint8_t>(3, 1)), std::invalid_argument);
  c.grouping = "knn";
  EXPECT_THROW(c.Validate(), std::invalid_argument);
}

TEST(Network, MovedAndJoinedBatchesKeepTheirIgnoredTokens) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  patch::Points pool;
  for (int i = 0; i < 400; ++i) pool.emplace_back(u(rng), u(rng), 0.1f * u(rng));
  const patch::PatchSet a = patch::SoftGroup(pool, patch::FpsCentres(pool, 8), 16, 0.5f);
  detail::Batch batch = detail::ToBatch({a, a});
  batch.ignored = torch::zeros({2, 8}, torch::kBool);
  batch.ignored[1][3] = true;
  const detail::Batch moved =
      detail::MoveBatch(batch, torch::eye(3).unsqueeze(0).expand({2, 3, 3}), torch::zeros({2, 3}));
  ASSERT_TRUE(moved.ignored.defined());
  EXPECT_TRUE(torch::equal(moved.ignored, batch.ignored));
  const detail::Batch joined = detail::Cat({batch, moved});
  ASSERT_TRUE(joined.ignored.defined());
  EXPECT_TRUE(torch::equal(joined.ignored, torch::cat({batch.ignored, batch.ignored}, 0)));
  EXPECT_THROW(detail::Cat({batch, detail::ToBatch({a})}), std::invalid_argument);
}

TEST(Network, MotionsEqualMovedBlocks) {
  const Model m = Model::Create(ModelConfig::Preset("small"), 5);
  const patch::PatchSet block = SomeBlock(m, 6);
  Eigen::Matrix4f motion = Eigen::Matrix4f::Identity();
  motion.topLeftCorner<3, 3>() =
      Eigen::AngleAxisf(0.4f, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  motion(0, 3) = 0.1f;
  const auto batched = m.FeaturesUnderMotions(block, {Eigen::Matrix4f::Identity(), motion});
  const auto direct = m.Features(
      {block, patch::Move(block, motion.topLeftCorner<3, 3>(), motion.topRightCorner<3, 1>())});
  EXPECT_LT((batched[0] - direct[0]).norm(), 1e-4f * direct[0].norm());
  EXPECT_LT((batched[1] - direct[1]).norm(), 1e-4f * direct[1].norm());
  EXPECT_GT((batched[1] - batched[0]).norm(), 1e-3f * direct[0].norm());  // pose-sensitive
}

TEST(Network, SaveLoadIsBitExact) {
  testing::TempDir dir;
  const Model m = Model::Create(ModelConfig::Preset("small"), 7);
  ModelMetadata meta;
  meta.name = "unit";
  meta.version = "1";
  m.Save(dir.File("repo/unit/1"), meta);
  const Model back = Model::LoadFromRepository(dir.File("repo"), "unit");
  const patch::PatchSet block = SomeBlock(m, 8);
  const Eigen::VectorXf a = m.Features({block})[0], b = back.Features({block})[0];
  EXPECT_EQ(a, b);
  EXPECT_EQ(back.metadata().name, "unit");
  EXPECT_THROW(Model::Load(dir.File("nothing")), std::runtime_error);
  testing::WriteText(dir.File("repo/unit/1/weights.pt"), "not weights");
  EXPECT_THROW(Model::Load(dir.File("repo/unit/1")), std::runtime_error);
}

// A full disk while a model is written (simulated by a file-size limit in a child process:
// the write fails with EFBIG as it would with ENOSPC) leaves the old version intact and no
// temp folder behind.
TEST(Network, AFullDiskWhileSavingLeavesTheOldModelIntact) {
  testing::TempDir dir;
  const Model old_model = Model::Create(ModelConfig::Preset("small"), 7);
  ModelMetadata meta;
  meta.name = "unit";
  meta.version = "1";
  const std::string target = dir.File("repo/unit/1");
  old_model.Save(target, meta);
  const std::vector<uint8_t> before = testing::ReadBytes(target + "/weights.pt");
  const pid_t child = fork();
  if (child == 0) {
    signal(SIGXFSZ, SIG_IGN);
    const rlimit limit{256 * 1024, 256 * 1024};  // far below the weights' size
    setrlimit(RLIMIT_FSIZE, &limit);
    int code = 0;
    try {
      Model::Create(ModelConfig::Preset("small"), 8).Save(target, meta);  // replaces version 1
    } catch (const std::exception&) {
      code |= 1;
    }
    try {
      io::WriteFileAtomically(dir.File("repo/DEFAULT"), std::string(512 * 1024, 'x'));
    } catch (const std::exception&) {
      code |= 2;
    }
    _exit(code);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 3) << "1: the model write failed, 2: the DEFAULT write failed";
  EXPECT_EQ(testing::ReadBytes(target + "/weights.pt"), before);
  std::vector<std::string> left;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir.File("repo")))
    left.push_back(std::filesystem::relative(e.path(), dir.File("repo")).string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"unit", "unit/1", "unit/1/config.json",
                                            "unit/1/metadata.json", "unit/1/weights.pt"}));
  EXPECT_NO_THROW(Model::Load(target));
}

}  // namespace
}  // namespace lprnet::model
