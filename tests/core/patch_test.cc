// Grouping is equivariant to rigid motion; masking follows its settings.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include "lprnet/model/repository.h"
#include "lprnet/patch/patch.h"
#include "test_util.h"

namespace lprnet::patch {
namespace {

Points RandomBlock(std::size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Points p;
  for (std::size_t i = 0; i < n; ++i) p.emplace_back(u(rng), u(rng), 0.2f * u(rng));
  return p;
}

class Equivariance : public ::testing::TestWithParam<Grouping> {};

TEST_P(Equivariance, PatchesMoveWithTheBlock) {
  const Points block = RandomBlock(2000, 3);
  std::mt19937_64 rng(9);
  std::normal_distribution<float> n(0.0f, 1.0f);
  const Eigen::Matrix3f r =
      Eigen::AngleAxisf(0.7f, Eigen::Vector3f(n(rng), n(rng), n(rng)).normalized())
          .toRotationMatrix();
  const Eigen::Vector3f t(0.3f, -0.2f, 0.1f);
  Points moved;
  for (const auto& p : block) moved.push_back(r * p + t);
  GroupSettings s;
  s.input_points = 512;
  s.groups = 32;
  s.group_size = 16;
  s.grouping = GetParam();
  const PatchSet a = Group(block, s), b = Group(moved, s);
  const PatchSet a_moved = Move(a, r, t);
  ASSERT_EQ(a.centres.size(), b.centres.size());
  for (std::size_t i = 0; i < a.centres.size(); ++i) {
    EXPECT_LT((a_moved.centres[i] - b.centres[i]).norm(), 1e-5f) << "centre " << i;
  }
  for (std::size_t i = 0; i < a.relative.size(); ++i) {
    EXPECT_LT((a_moved.relative[i] - b.relative[i]).norm(), 1e-5f) << "point " << i;
  }
  EXPECT_EQ(a.scale, b.scale);
}

// Anchored grouping (issue 12): around a block's own centres it is Group; around fixed centres
// a shifted block's patches carry the shift in their content, where self-centred patches
// (the equivariance above) hide it.
TEST_P(Equivariance, AnchoredPatchesCarryAShiftInTheirContent) {
  // Structure is what a shift shows against (a uniform random cloud looks the same shifted):
  // 40 tight clusters of 50 points, far apart compared with the shift.
  Points block;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::normal_distribution<float> spread(0.0f, 0.004f);
  for (int c = 0; c < 40; ++c) {
    const Eigen::Vector3f at(static_cast<float>(c % 8) * 0.3f - 1, static_cast<float>(c / 8) * 0.3f,
                             0.1f * u(rng));
    for (int i = 0; i < 50; ++i)
      block.push_back(at + Eigen::Vector3f(spread(rng), spread(rng), spread(rng)));
  }
  GroupSettings s;
  s.input_points = 2000;
  s.groups = 32;
  s.group_size = 8;  // within one cluster at msFPS's finest scale (the whole block)
  s.grouping = GetParam();
  const PatchSet own = Group(block, s);
  const PatchSet around = GroupAround(block, own.centres, s);
  EXPECT_EQ(around.centres, own.centres);
  EXPECT_EQ(around.relative, own.relative);
  EXPECT_EQ(around.scale, own.scale);
  const Eigen::Vector3f t(0.04f, -0.03f, 0.0f);  // below the patches' extent
  Points shifted;
  for (const auto& p : block) shifted.push_back(p + t);
  const PatchSet moved = GroupAround(shifted, own.centres, s);
  // Patches of msFPS's coarser scales span several clusters; the finest shows the content.
  Eigen::Vector3f mean_own = Eigen::Vector3f::Zero(), mean_moved = Eigen::Vector3f::Zero();
  float count = 0;
  for (std::size_t i = 0; i < own.relative.size(); ++i) {
    if (own.scale[i / s.group_size] != 0) continue;
    mean_own += own.relative[i];
    mean_moved += moved.relative[i];
    ++count;
  }
  mean_own /= count;
  mean_moved /= count;
  // Each patch still holds its cluster, now seen moved by the shift (less the pull of the
  // nearest-neighbour choice towards the centre).
  const Eigen::Vector3f seen = mean_moved - mean_own;
  EXPECT_LT((seen - t).norm(), 0.25f * t.norm()) << seen.transpose();
  // Self-centred grouping of the shifted block has the same content as the original.
  const PatchSet self = Group(shifted, s);
  for (std::size_t i = 0; i < own.relative.size(); ++i)
    EXPECT_LT((self.relative[i] - own.relative[i]).norm(), 1e-5f);
  Points tiny(s.group_size - 1, Eigen::Vector3f::Zero());
  EXPECT_THROW(GroupAround(tiny, own.centres, s), std::invalid_argument);
}

// Soft levels (issue 12): FPS prefixes growing 4x per level, radii about 2x apart, the
// reference's radii shared, and the pools of a moved block equal to the moved pools (IC-LK
// samples the source once and moves the sample).
TEST(Patch, SoftLevelsArePrefixesThatMoveWithTheBlock) {
  const Points block = RandomBlock(3000, 5);
  const auto levels = SoftLevels(block, 1024, 3, 2.5f);
  ASSERT_EQ(levels.size(), 3u);
  EXPECT_EQ(levels[0].pool.size(), 64u);
  EXPECT_EQ(levels[1].pool.size(), 256u);
  EXPECT_EQ(levels[2].pool.size(), 1024u);
  for (std::size_t i = 0; i < levels[0].pool.size(); ++i)
    EXPECT_EQ(levels[0].pool[i], levels[2].pool[i]);
  // Radius 2.5 spacings of a 2 x 2 block: 2.5 * sqrt(4 / n), up to the pool's bounding box.
  EXPECT_NEAR(levels[2].radius, 2.5f * std::sqrt(4.0f / 1024), 0.01f);
  EXPECT_NEAR(levels[0].radius / levels[1].radius, 2.0f, 0.1f);
  const auto centres = FpsCentres(block, 16);
  for (std::size_t i = 0; i < centres.size(); ++i) EXPECT_EQ(centres[i], levels[0].pool[i]);
  Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
  m.topLeftCorner<3, 3>() = Eigen::AngleAxisf(0.4f, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  m(0, 3) = 0.2f;
  const auto moved = SoftLevels(Transformed(block, m), 1024, 3, 2.5f, &levels);
  const Points expected = Transformed(levels[1].pool, m);
  for (std::size_t i = 0; i < expected.size(); ++i)
    EXPECT_LT((moved[1].pool[i] - expected[i]).norm(), 1e-5f);
  for (std::size_t l = 0; l < 3; ++l) EXPECT_EQ(moved[l].radius, levels[l].radius);
  // Members in units of the radius, weighted (1 - d^2)^2 inside it and nothing beyond it.
  const PatchSet p = SoftGroup(levels[1].pool, centres, 32, levels[1].radius);
  ASSERT_EQ(p.weight.size(), 16u * 32u);
  std::size_t outside = 0;
  for (std::size_t i = 0; i < p.relative.size(); ++i) {
    const float d2 = p.relative[i].squaredNorm();
    if (p.weight[i] == 0) ++outside;
    EXPECT_LE(d2, 1.0f + 1e-5f);
    if (p.weight[i] > 0) {
      EXPECT_NEAR(p.weight[i], (1 - d2) * (1 - d2), 1e-5f);
    }
  }
  // 32 members of a 256-point pool reach past 2.5 spacings (centres on the block's edge lose
  // half their disc); most patches still hold several weighted members.
  EXPECT_GT(outside, 0u);
  EXPECT_LT(outside, 3 * p.weight.size() / 4);
  EXPECT_THROW(SoftGroup(levels[1].pool, centres, 32, 0.0f), std::invalid_argument);
  GroupSettings soft;
  soft.grouping = Grouping::kSoft;
  EXPECT_THROW(Group(block, soft), std::invalid_argument);
}

// Soft patches search the pool in a grid of radius-sized cells: the weighted members equal
// those of the k nearest pool points by a full scan, in the same order, bit for bit, for
// patches that hold fewer and more than group_size points within the radius.
TEST(Patch, SoftGroupsWeightedMembersEqualAFullScan) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-1, 1);
  Points pool;
  for (int i = 0; i < 3000; ++i) pool.emplace_back(u(rng), u(rng), 0.1f * u(rng));
  const auto centres = FpsCentres(pool, 40);
  for (const float radius : {0.05f, 0.12f, 0.3f}) {
    const PatchSet p = SoftGroup(pool, centres, 32, radius);
    const auto members = KNearest(pool, centres, 32);
    std::size_t full = 0;
    for (std::size_t g = 0; g < centres.size(); ++g) {
      std::size_t weighted = 0;
      for (std::size_t j = 0; j < 32; ++j) {
        const Eigen::Vector3f q = (pool[members[g][j]] - centres[g]) / radius;
        const float d2 = q.squaredNorm();
        if (d2 >= 1) continue;
        ASSERT_EQ(p.relative[g * 32 + weighted], q) << g;
        ASSERT_EQ(p.weight[g * 32 + weighted], (1 - d2) * (1 - d2)) << g;
        ++weighted;
      }
      for (std::size_t j = weighted; j < 32; ++j) EXPECT_EQ(p.weight[g * 32 + j], 0.0f);
      if (weighted == 32) ++full;
    }
    if (radius > 0.2f) {
      EXPECT_GT(full, 0u);  // more than 32 within the radius
    }
    if (radius < 0.1f) {
      EXPECT_LT(full, 40u);  // fewer
    }
  }
}

INSTANTIATE_TEST_SUITE_P(BothGroupings, Equivariance,
                         ::testing::Values(Grouping::kKnn, Grouping::kMsFps));

TEST(Patch, FpsSpreadsAndStartsAtTheGivenIndex) {
  const Points block = RandomBlock(1000, 4);
  const auto idx = FarthestPointSample(block, 50, 7);
  ASSERT_EQ(idx.size(), 50u);
  EXPECT_EQ(idx[0], 7u);
  EXPECT_EQ(std::set<std::size_t>(idx.begin(), idx.end()).size(), 50u);
  // The second point is the farthest from the first.
  float far = 0;
  for (const auto& p : block) far = std::max(far, (p - block[7]).norm());
  EXPECT_FLOAT_EQ((block[idx[1]] - block[7]).norm(), far);
}

// The exhaustive FPS (every distance updated for every sample, lowest index among equals): the
// oracle of the pruned one.
std::vector<std::size_t> ExhaustiveFps(const Points& points, std::size_t m, std::size_t start) {
  std::vector<float> best(points.size(), std::numeric_limits<float>::infinity());
  std::vector<std::size_t> chosen;
  std::size_t current = start;
  for (std::size_t s = 0; s < std::min(m, points.size()); ++s) {
    chosen.push_back(current);
    const Eigen::Vector3f c = points[current];
    for (std::size_t i = 0; i < points.size(); ++i) {
      const float dx = points[i].x() - c.x(), dy = points[i].y() - c.y(),
                  dz = points[i].z() - c.z();
      const float d = dx * dx + dy * dy + dz * dz;
      best[i] = d < best[i] ? d : best[i];
    }
    current = static_cast<std::size_t>(std::max_element(best.begin(), best.end()) - best.begin());
  }
  return chosen;
}

TEST(Patch, PrunedFpsEqualsTheExhaustiveScan) {
  std::mt19937_64 rng(21);
  std::normal_distribution<float> n(0.0f, 1.0f);
  // A flat tile, clusters far apart (empty cells between), a lattice with exact ties and
  // duplicates, a line, and a single repeated point; samples below and from kGridFpsSamples.
  std::vector<Points> clouds = {RandomBlock(3000, 5)};
  Points clusters;
  for (int c = 0; c < 5; ++c) {
    const Eigen::Vector3f at(40.0f * c, -15.0f * c, 2.0f * c);
    for (int i = 0; i < 400; ++i)
      clusters.push_back(at + 0.5f * Eigen::Vector3f(n(rng), n(rng), n(rng)));
  }
  clouds.push_back(clusters);
  Points lattice;
  for (int x = 0; x < 30; ++x) {
    for (int y = 0; y < 30; ++y) {
      for (int k = 0; k < 2; ++k) lattice.emplace_back(0.5f * x, 0.5f * y, 0.0f);
    }
  }
  clouds.push_back(lattice);
  Points line;
  for (int i = 0; i < 1500; ++i) line.emplace_back(0.01f * i, 0.0f, 0.0f);
  clouds.push_back(line);
  clouds.push_back(Points(2 * kGridFpsSamples + 10, Eigen::Vector3f(1, 2, 3)));
  for (const Points& c : clouds) {
    ASSERT_GE(c.size() / 2, kGridFpsSamples);
    for (std::size_t m : {std::size_t{64}, c.size() / 2, c.size(), c.size() + 5}) {
      for (std::size_t start : {std::size_t{0}, c.size() / 3}) {
        EXPECT_EQ(FarthestPointSample(c, m, start), ExhaustiveFps(c, m, start))
            << c.size() << " points, " << m << " samples from " << start;
      }
    }
  }
}

TEST(Patch, TokenWeightsSumMembersAndCoverageNeedsTheReference) {
  const Points pool = RandomBlock(600, 12);
  const auto centres = FpsCentres(pool, 8);
  const PatchSet p = SoftGroup(pool, centres, 16, 0.3f);
  const auto w = TokenWeights(p);
  ASSERT_EQ(w.size(), 8u);
  for (std::size_t t = 0; t < 8; ++t) {
    double sum = 0;
    for (std::size_t k = 0; k < 16; ++k) sum += p.weight[t * 16 + k];
    EXPECT_DOUBLE_EQ(w[t], sum);
    EXPECT_GT(w[t], 0.0);
  }
  EXPECT_TRUE(Covers(0.45, 1.0, 0.45));
  EXPECT_FALSE(Covers(0.44, 1.0, 0.45));
  EXPECT_FALSE(Covers(1.0, 0.0, 0.45));  // nothing to cover
  EXPECT_EQ(Uncovered({0.45, 0.44, 1.0, 2.0}, {1.0, 1.0, 0.0, 1.0}, 0.45),
            (std::vector<uint8_t>{0, 1, 1, 0}));
  EXPECT_THROW(Uncovered({1.0}, {1.0, 1.0}, 0.45), std::invalid_argument);
}

// IRLS weights: uncovered tokens 0; covered ones 1 up to scale x the median covered norm
// (uncovered norms do not count towards it), beyond it the threshold over the norm.
TEST(Patch, RobustTokenWeightsAreHuberAboutTheMedianCoveredToken) {
  const std::vector<double> norm = {1.0, 2.0, 3.0, 8.0, 100.0};
  const std::vector<uint8_t> uncovered = {0, 0, 0, 0, 1};
  // Covered norms 1, 2, 3, 8: the median taken is 3 (the upper middle).
  const auto w = RobustTokenWeights(norm, uncovered, 1.0);
  EXPECT_EQ(w, (std::vector<double>{1.0, 1.0, 1.0, 3.0 / 8.0, 0.0}));
  EXPECT_EQ(RobustTokenWeights(norm, uncovered, 0.0), (std::vector<double>{1, 1, 1, 1, 0}));
  EXPECT_EQ(RobustTokenWeights(norm, {1, 1, 1, 1, 1}, 1.0), (std::vector<double>(5, 0.0)));
  // A zero median (an exact copy at the truth) leaves every covered token at 1.
  EXPECT_EQ(RobustTokenWeights({0, 0, 0, 5}, {0, 0, 0, 0}, 1.0), (std::vector<double>{1, 1, 1, 1}));
  EXPECT_THROW(RobustTokenWeights({1.0}, {0, 0}, 1.0), std::invalid_argument);
}

TEST(Patch, MsFpsPatchExtentFollowsScaleNotRawDensity) {
  // A block dense on one half: KNN patches shrink where points crowd, msFPS patches do not.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points block;
  for (int i = 0; i < 8000; ++i) block.emplace_back(-1 + u(rng), 2 * u(rng) - 1, 0);  // dense half
  for (int i = 0; i < 800; ++i) block.emplace_back(u(rng), 2 * u(rng) - 1, 0);        // sparse half
  auto extents = [&](Grouping g) {
    GroupSettings s;
    s.input_points = 512;
    s.groups = 48;
    s.group_size = 16;
    s.scales = 1;
    s.grouping = g;
    const PatchSet p = Group(block, s);
    double dense = 0, sparse = 0;
    int nd = 0, ns = 0;
    for (std::size_t i = 0; i < p.groups; ++i) {
      float r = 0;
      for (std::size_t k = 0; k < p.group_size; ++k)
        r = std::max(r, p.relative[i * p.group_size + k].norm());
      if (p.centres[i].x() < -0.1f) dense += r, ++nd;
      if (p.centres[i].x() > 0.1f) sparse += r, ++ns;
    }
    return (sparse / ns) / (dense / nd);
  };
  EXPECT_GT(extents(Grouping::kKnn), 2.0);    // ~sqrt(10) apart
  EXPECT_LT(extents(Grouping::kMsFps), 1.5);  // uniform spacing from FPS
}

TEST(Patch, MaskRatioAndContiguousBlocks) {
  const Points block = RandomBlock(3000, 6);
  GroupSettings gs;
  gs.groups = 40;
  const PatchSet p = Group(block, gs);
  MaskSettings s;
  s.ratio = 0.6;
  s.block_share = 1.0;
  const auto m = HybridMask(p, s, 11);
  EXPECT_EQ(std::count(m.begin(), m.end(), true), 24);
  // Pure block masking removes areas: masked centres sit closer to other masked centres than
  // random masking would put them.
  auto mean_nn_masked = [&](const std::vector<bool>& mask) {
    double sum = 0;
    int count = 0;
    for (std::size_t i = 0; i < p.groups; ++i) {
      if (!mask[i]) continue;
      int same = 0;
      std::vector<std::pair<float, std::size_t>> d;
      for (std::size_t j = 0; j < p.groups; ++j) {
        if (j != i) d.emplace_back((p.centres[i] - p.centres[j]).norm(), j);
      }
      std::sort(d.begin(), d.end());
      for (int k = 0; k < 4; ++k) same += mask[d[k].second];
      sum += same / 4.0;
      ++count;
    }
    return sum / count;
  };
  MaskSettings random = s;
  random.block_share = 0.0;
  double block_score = 0, random_score = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    block_score += mean_nn_masked(HybridMask(p, s, seed));
    random_score += mean_nn_masked(HybridMask(p, random, seed));
    const auto r = HybridMask(p, random, seed);
    EXPECT_EQ(std::count(r.begin(), r.end(), true), 24);
  }
  EXPECT_GT(block_score, random_score * 1.1);
  EXPECT_EQ(HybridMask(p, s, 3), HybridMask(p, s, 3));
}

}  // namespace
}  // namespace lprnet::patch

namespace lprnet::model {
namespace {

// The CLI's `--method pointnetlk` and the server's name-only model specs take the newest
// version: numbers compare as numbers, and a folder without a config is no version.
TEST(Repository, TheLatestVersionIsTheHighestNumberWithAConfig) {
  testing::TempDir dir;
  for (const char* v : {"2", "9", "10", "11"}) std::filesystem::create_directories(dir.File(v));
  for (const char* v : {"2", "9", "10"}) testing::WriteText(dir.File(v) + "/config.json", "{}");
  EXPECT_EQ(LatestVersion(dir.path().string()), "10");
  EXPECT_TRUE(VersionLess("9", "10"));
  EXPECT_FALSE(VersionLess("10", "9"));
  EXPECT_EQ(LatestVersion(dir.File("none")), "");
  const std::string shipped = std::string(LPRNET_SOURCE_DIR) + "/models/";
  EXPECT_EQ(LatestVersion(shipped + "pointnetlk"), "3");
  EXPECT_EQ(LatestVersion(shipped + "default"), "5");
}

}  // namespace
}  // namespace lprnet::model
