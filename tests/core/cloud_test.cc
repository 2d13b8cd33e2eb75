#include "lprnet/cloud/point_cloud.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "lprnet/cloud/parallel.h"

namespace lprnet::cloud {
namespace {

PointCloud Make(std::size_t n, bool with_intensity) {
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    c.xyz.emplace_back(double(i), 2.0 * i, 3.0 * i);
    if (with_intensity) c.intensity.push_back(static_cast<uint16_t>(i + 10));
  }
  return c;
}

TEST(PointCloud, AppendZeroFillsAttributesPresentOnOneSide) {
  PointCloud a = Make(2, false);
  a.Append(Make(3, true));
  ASSERT_EQ(a.size(), 5u);
  ASSERT_EQ(a.intensity.size(), 5u);
  EXPECT_EQ(a.intensity[0], 0);
  EXPECT_EQ(a.intensity[2], 10);
  a.Append(Make(1, false));
  EXPECT_EQ(a.intensity.size(), 6u);
  EXPECT_NO_THROW(a.CheckConsistent());
}

TEST(PointCloud, FilterKeepsOrderAndAttributes) {
  PointCloud c = Make(5, true);
  c.Filter({true, false, true, false, true});
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(c.xyz[1].x(), 2.0);
  EXPECT_EQ(c.intensity[2], 14);
}

TEST(PointCloud, InconsistentAttributeIsReported) {
  PointCloud c = Make(3, true);
  c.intensity.pop_back();
  EXPECT_THROW(c.CheckConsistent(), std::logic_error);
}

TEST(PointCloud, BoundsAndNames) {
  PointCloud c = Make(4, true);
  const Bounds b = c.ComputeBounds();
  EXPECT_EQ(b.min, Eigen::Vector3d(0, 0, 0));
  EXPECT_EQ(b.max, Eigen::Vector3d(3, 6, 9));
  EXPECT_EQ(c.AttributeNames(), std::vector<std::string>{"intensity"});
  EXPECT_TRUE(PointCloud().ComputeBounds().Empty());
}

// Pieces of uneven size: every index runs once, a free thread takes the next (one slow piece
// does not hold the indices behind it), and the lowest failing index's error is the one seen.
TEST(Parallel, EveryIndexRunsOnceAndTheFirstErrorByIndexIsRethrown) {
  std::vector<std::atomic<int>> runs(40);
  std::vector<std::thread::id> by(runs.size());
  ParallelFor(runs.size(), 2, [&](std::size_t i) {
    if (i == 0) std::this_thread::sleep_for(std::chrono::milliseconds(500));
    ++runs[i];
    by[i] = std::this_thread::get_id();
  });
  for (const auto& r : runs) EXPECT_EQ(r.load(), 1);
  std::size_t beside_the_slow_one = 0;
  for (std::size_t i = 1; i < by.size(); ++i) beside_the_slow_one += by[i] != by[0];
  EXPECT_EQ(beside_the_slow_one, by.size() - 1);
  try {
    ParallelFor(10, 3, [](std::size_t i) {
      if (i == 7 || i == 4) throw std::runtime_error(std::to_string(i));
    });
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "4");
  }
}

}  // namespace
}  // namespace lprnet::cloud
