// Internal to core: the k-d tree an IcpTarget holds, for stages that search the same target
// for other figures (the chain's NN-RMSE) instead of building a second tree.
#pragma once

#include "../common/centred_kdtree.h"
#include "lprnet/solve/icp.h"

namespace lprnet::solve {

const detail::CentredKdTree& TreeOf(const IcpTarget& target);

}  // namespace lprnet::solve
