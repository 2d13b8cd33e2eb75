// NN-RMSE against a k-d tree the caller keeps, for a chain that measures one target several
// times (the delivered pose, the start of refinement, the result). Internal to core.
#pragma once

#include "../common/centred_kdtree.h"
#include "lprnet/eval/metrics.h"

namespace lprnet::eval {

/// As NearestNeighbourRmse(source, target, cap), with `tree` built on `target`.
NnStats NearestNeighbourRmse(const cloud::PointCloud& source, const cloud::PointCloud& target,
                             const detail::CentredKdTree& tree, double cap);

}  // namespace lprnet::eval
