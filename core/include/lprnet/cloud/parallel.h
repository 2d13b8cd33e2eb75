// Fan-out over the machine's cores for the stages that split into independent pieces (yaws,
// rasters, tiles). Plain threads: each call is coarse enough that a pool would buy nothing.
#pragma once

#include <cstddef>
#include <functional>

namespace lprnet::cloud {

/// Threads the stages use: $LPRNET_THREADS when set (1..256), else the machine's cores.
unsigned DefaultThreads();

/// Runs job(i) for i in [0, n) on up to `threads` threads, each taking the next index when free
/// (pieces of uneven size); the first exception by index is rethrown once all have finished.
void ParallelFor(std::size_t n, unsigned threads, const std::function<void(std::size_t)>& job);

}  // namespace lprnet::cloud
