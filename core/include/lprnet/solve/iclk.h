// Feature-metric inverse-compositional Lucas-Kanade on SE(3) (the paper's Eqs. 6-11) with a
// model; part of the torch-linked lprnet_learned library.
#pragma once

#include <memory>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/model/model.h"
#include "lprnet/solve/learned.h"

namespace lprnet::solve {

/// Registers source to target starting from `initial` (source -> target). Both clouds are
/// centred on the target's centroid and divided by the model's scale_m; each is grouped once
/// and its patches moved rigidly, and the result is mapped back to the clouds' frame exactly.
IclkResult RegisterIclk(const model::Model& model, const cloud::PointCloud& source,
                        const cloud::PointCloud& target,
                        const Eigen::Matrix4d& initial = Eigen::Matrix4d::Identity(),
                        const IclkSettings& settings = {});

/// The model as the pipeline's learned solver (shares its resident weights).
std::shared_ptr<const LearnedSolver> MakeLearnedSolver(const model::Model& model);

}  // namespace lprnet::solve
