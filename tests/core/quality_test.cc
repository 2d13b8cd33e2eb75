// The quality verdict: its rules, its figures on real positive and negative pairs, the refusal
// of georeferenced clouds that lie far apart, and the calibration that chooses its bounds.
#include <gtest/gtest.h>

#include <cmath>

#include "lprnet/io/formats.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/quality.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "test_util.h"

namespace lprnet::pipeline {
namespace {

Quality Solid() {
  Quality q;
  q.solved = true;
  q.inlier_distance_m = 0.5;
  q.overlap = 1.0;
  q.inliers_before = 0.1;
  q.inliers_after = 0.95;
  q.inlier_rmse_m = 0.17;
  q.constraint = 0.02;
  q.peak = 0.1;
  q.coarse_margin = 0.6;
  return q;
}

bool Mentions(const Quality& q, const std::string& what) {
  for (const auto& r : q.reasons)
    if (r.find(what) != std::string::npos) return true;
  return false;
}

TEST(Quality, TheVerdictFollowsEachBound) {
  const QualitySettings s;
  Quality q = Solid();
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kGood);
  EXPECT_TRUE(q.reasons.empty());

  q = Solid();
  q.inliers_after = s.good_inliers - 0.01;
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kUncertain);
  EXPECT_TRUE(Mentions(q, "inlier share"));

  q = Solid();
  q.constraint = s.good_constraint / 2;
  q.weakest = "translation along (1.00, 0.00, 0.00)";
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kUncertain);
  EXPECT_TRUE(Mentions(q, "translation along (1.00"));

  q = Solid();
  q.coarse_margin = s.good_margin / 2;
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kUncertain);
  EXPECT_TRUE(Mentions(q, "coarse margin"));
  q = Solid();
  q.coarse_margin = std::nan("");  // no coarse stage ran: nothing to hold against it
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kGood);

  q = Solid();
  q.inliers_after = s.failed_inliers / 2;
  q.inlier_rmse_m = s.good_rmse_m * 2;
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kFailed);
  ASSERT_EQ(q.reasons.size(), 2u);
  EXPECT_TRUE(Mentions(q, "inlier share"));
  EXPECT_TRUE(Mentions(q, "inlier RMSE"));

  q = Solid();
  q.solved = false;
  Judge(q, s);
  EXPECT_EQ(q.verdict, Verdict::kFailed);

  EXPECT_TRUE(AtLeast(Verdict::kGood, Verdict::kUncertain));
  EXPECT_FALSE(AtLeast(Verdict::kFailed, Verdict::kUncertain));
  EXPECT_EQ(ParseVerdict("uncertain"), Verdict::kUncertain);
  EXPECT_THROW(ParseVerdict("fine"), std::invalid_argument);
}

// One tile of real LiDAR: its simulated pair is good; the same tile against another place, a
// flat field and its mirror image are not.
class QualityOnRealTiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    clouds_ = new std::vector<cloud::PointCloud>(BenchClouds(testing::DataDir().string()));
  }
  static void TearDownTestSuite() { delete clouds_; }
  static cloud::PointCloud Tile(std::size_t file, uint64_t seed) {
    return BenchTile((*clouds_)[file], seed, 3000);
  }
  static std::vector<cloud::PointCloud>* clouds_;
};
std::vector<cloud::PointCloud>* QualityOnRealTiles::clouds_ = nullptr;

TEST_F(QualityOnRealTiles, APositivePairIsGood) {
  const sim::SimulatedPair p = sim::SimulatePaper(Tile(0, 100), 1000);
  const RegisterResult r = Register(p.source, p.target);
  const Quality& q = r.quality;
  EXPECT_EQ(q.verdict, Verdict::kGood) << (q.reasons.empty() ? "" : q.reasons[0]);
  EXPECT_TRUE(q.solved);
  EXPECT_GT(q.inliers_after, 0.9);
  EXPECT_LT(q.inliers_before, q.inliers_after);
  EXPECT_GT(q.coarse_margin, 0.3);
  EXPECT_GT(q.constraint, RegisterSettings{}.quality.good_constraint);
  ASSERT_EQ(q.eigenvalues.size(), 6u);
  EXPECT_EQ(q.eigenvalues[0], q.constraint);
  EXPECT_GE(q.eigenvalues[5], q.eigenvalues[0]);
  EXPECT_GT(q.overlap, 0.95);
}

TEST_F(QualityOnRealTiles, NegativePairsAreNeverGood) {
  const cloud::PointCloud tile = Tile(0, 100), other = Tile(1, 200);
  for (const std::string kind : {"unrelated", "flat", "mirrored"}) {
    const sim::SimulatedPair p = sim::SimulateNegative(kind, tile, other, 8919);
    const RegisterResult r = Register(p.source, p.target);
    EXPECT_NE(r.quality.verdict, Verdict::kGood) << kind;
    EXPECT_FALSE(r.quality.reasons.empty()) << kind;
    if (kind == "flat") {  // the field pins height and tilt only
      EXPECT_LT(r.quality.constraint, 1e-3);
      EXPECT_TRUE(Mentions(r.quality, "pose constraint"));
    }
  }
}

TEST(Quality, DistantGeoreferencedCloudsAreRefusedBeforeSolving) {
  const cloud::PointCloud oregon = io::ReadCloud(testing::DataFile("lidar/autzen_trim.las"));
  const cloud::PointCloud indiana = io::ReadCloud(testing::DataFile("cross_source/pc.las"));
  const RegisterResult r = Register(oregon, indiana);
  EXPECT_FALSE(r.quality.solved);
  EXPECT_EQ(r.quality.verdict, Verdict::kFailed);
  ASSERT_EQ(r.quality.reasons.size(), 1u);
  const std::string& why = r.quality.reasons[0];
  EXPECT_NE(why.find("footprints do not overlap"), std::string::npos) << why;
  EXPECT_NE(why.find("EPSG:32616"), std::string::npos) << why;
  EXPECT_NE(why.find("Lambert"), std::string::npos) << why;  // the source's own CRS
  EXPECT_TRUE(r.transform.isIdentity());
  EXPECT_EQ(r.iterations, 0);
  // Without a CRS the same coordinates are only numbers: the search runs and the figures judge.
  cloud::PointCloud a = oregon, b = indiana;
  preprocess::ToMetres(a);
  a.crs = b.crs = cloud::Crs{};
  RegisterSettings s;
  s.remove_ground = false;
  EXPECT_TRUE(Register(a, b, s).quality.solved);
}

QualityRun MakeRun(bool negative, bool strict, double rmse, double margin) {
  QualityRun r;
  r.negative = negative;
  r.strict = r.loose = strict;
  r.quality = Solid();
  r.quality.inlier_rmse_m = rmse;
  r.quality.coarse_margin = margin;
  return r;
}

TEST(Quality, CalibrationKeepsNegativesOutAndCentresTheBounds) {
  std::vector<QualityRun> runs;
  for (int i = 0; i < 10; ++i) {
    runs.push_back(MakeRun(false, true, 0.15 + 0.005 * i, 0.5 + 0.02 * i));  // strict successes
    runs.push_back(MakeRun(true, false, 0.32 + 0.005 * i, 0.5));  // negatives: loose residuals
    runs.push_back(MakeRun(true, false, 0.18, 0.01 * i));         // ... or no margin
  }
  const QualitySettings s = CalibrateQuality(runs, QualitySettings{});
  int good_strict = 0, good_bad = 0;
  for (const auto& r : runs) {
    const bool good = Rejudge(r, s) == Verdict::kGood;
    good_strict += good && r.strict;
    good_bad += good && r.negative;
  }
  EXPECT_EQ(good_bad, 0);
  EXPECT_EQ(good_strict, 10);
  // Each bound away from both classes, not at the first value that separates them.
  EXPECT_GT(s.good_rmse_m, 0.21);
  EXPECT_LT(s.good_rmse_m, 0.3);
  EXPECT_GT(s.good_margin, 0.12);
  EXPECT_LE(s.good_margin, 0.5);
  // The design values stay as given.
  EXPECT_EQ(s.good_inliers, QualitySettings{}.good_inliers);
  EXPECT_EQ(s.good_overlap, QualitySettings{}.good_overlap);
}

}  // namespace
}  // namespace lprnet::pipeline
