#include "lprnet/solve/learned.h"

#include "lprnet/cloud/parallel.h"

namespace lprnet::solve {

std::vector<IclkResult> LearnedSolver::SolveTiles(std::size_t count, const TileMaker& make,
                                                  const IclkSettings& settings, unsigned threads,
                                                  const std::function<void()>& check) const {
  std::vector<IclkResult> out(count);
  cloud::ParallelFor(count, threads, [&](std::size_t i) {
    if (check) check();
    const TilePair tile = make(i);
    out[i] = Solve(tile.source, tile.target, Eigen::Matrix4d::Identity(), settings);
  });
  return out;
}

}  // namespace lprnet::solve
