#include "lprnet/solve/iclk.h"

#include <ATen/Parallel.h>
#include <omp.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <stdexcept>
#include <utility>

#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/patch/patch.h"
#include "lprnet/solve/se3.h"

namespace lprnet::solve {
namespace {

// Holds the calling thread's OpenMP team (libtorch's and OpenBLAS's intra-op threads) at one
// for a scope: the solve spreads its passes over threads itself, and intra-op threads left
// spinning between a pass's small products took the cores those threads needed (a bench
// tile's solve 337 -> 244 ms on 2 cores without them; docs/BENCHMARKS.md). libtorch sets a
// thread's team from its global count at the thread's first call (get_num_threads makes that
// call, inside libtorch); what is set after it is this thread's own, so the global count that
// concurrent requests share is left alone.
class OneOpenMpThread {
 public:
  OneOpenMpThread() : before_(at::get_num_threads()) { omp_set_num_threads(1); }
  ~OneOpenMpThread() { omp_set_num_threads(before_); }
  OneOpenMpThread(const OneOpenMpThread&) = delete;
  OneOpenMpThread& operator=(const OneOpenMpThread&) = delete;

 private:
  int before_;
};

// The network frame: (p - centre) / scale, float32 only after the subtraction.
patch::Points ToFrame(const cloud::PointCloud& c, const Eigen::Matrix4d& pre,
                      const Eigen::Vector3d& centre, double scale) {
  patch::Points out;
  out.reserve(c.size());
  const Eigen::Matrix3d r = pre.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = pre.topRightCorner<3, 1>();
  for (const auto& p : c.xyz) out.push_back(((r * p + t - centre) / scale).cast<float>());
  return out;
}

// Groupings of a block: one deterministic (all points through FPS) or several random subsets.
std::vector<patch::PatchSet> Groupings(const patch::Points& block, const patch::GroupSettings& g,
                                       int subsamples, uint64_t seed) {
  if (subsamples <= 1) return {patch::Group(block, g)};
  std::vector<patch::PatchSet> out;
  std::mt19937_64 rng(seed);
  for (int s = 0; s < subsamples; ++s) {
    patch::Points sub;
    std::bernoulli_distribution keep(0.7);
    for (const auto& p : block) {
      if (keep(rng)) sub.push_back(p);
    }
    out.push_back(patch::Group(sub.size() >= g.input_points ? sub : block, g));
  }
  return out;
}

// Mean feature over the groupings, for each motion (one batched pass per grouping).
std::vector<Eigen::VectorXd> Features(const model::Model& m,
                                      const std::vector<patch::PatchSet>& sets,
                                      const std::vector<Eigen::Matrix4f>& motions) {
  std::vector<Eigen::VectorXd> mean(
      motions.size(), Eigen::VectorXd::Zero(static_cast<Eigen::Index>(m.FeatureSize())));
  for (const auto& s : sets) {
    const auto f = m.FeaturesUnderMotions(s, motions);
    for (std::size_t i = 0; i < f.size(); ++i)
      mean[i] += f[i].cast<double>() / static_cast<double>(sets.size());
  }
  return mean;
}

// Anchored patches whose members stay the same points while they move (centres fixed): the
// Jacobian's perturbations then change every patch's content smoothly, where regrouping would
// swap members in and out at the KNN boundary and make finite differences noisy.
patch::PatchSet MoveMembers(const patch::PatchSet& p, const Eigen::Matrix4f& m) {
  patch::PatchSet out = p;
  const Eigen::Matrix3f r = m.topLeftCorner<3, 3>();
  const Eigen::Vector3f t = m.topRightCorner<3, 1>();
  for (std::size_t i = 0; i < p.groups; ++i) {
    const Eigen::Vector3f shift = r * p.centres[i] + t - p.centres[i];
    for (std::size_t j = 0; j < p.group_size; ++j) {
      Eigen::Vector3f& q = out.relative[i * p.group_size + j];
      q = r * q + shift;
    }
  }
  return out;
}

// Features of the compared cloud under candidate motions (network frame).
using FeatureFn = std::function<std::vector<Eigen::VectorXd>(const std::vector<Eigen::Matrix4f>&)>;
// Per-token coverage (sum of member weights) of the compared cloud at one motion; soft only.
using CoverageFn = std::function<std::vector<double>(const Eigen::Matrix4f&)>;

// The target's features under its motions and the source's at one pose: the run's first
// evaluation, in one go (a lone tile's threads then share the Jacobian's passes and the
// source's first one).
using FirstFn = std::function<std::pair<std::vector<Eigen::VectorXd>, Eigen::VectorXd>(
    const std::vector<Eigen::Matrix4f>&, const Eigen::Matrix4f&)>;

// The first evaluation as the target's, then the source's.
FirstFn OneAfterTheOther(FeatureFn target, FeatureFn source) {
  return [target = std::move(target), source = std::move(source)](
             const std::vector<Eigen::Matrix4f>& motions, const Eigen::Matrix4f& at) {
    return std::make_pair(target(motions), source({at})[0]);
  };
}

// What one IC-LK run compares: the first evaluation, the source's features under candidate
// motions, and for soft models both sides' coverage.
struct LkSides {
  FirstFn first;
  FeatureFn source;
  CoverageFn target_coverage = {}, source_coverage = {};
};

// One IC-LK run on one pair of sides, from and into `current` (network frame).
// `reach` scales the Jacobian's step and the step clamp (a coarse level's patches are wider).
void RunLk(const LkSides& sides, const IclkSettings& s, double reach, bool first,
           Eigen::Matrix4d* current, IclkResult* r, bool full_step_first = false) {
  const FeatureFn& source_features = sides.source;
  const CoverageFn& target_coverage = sides.target_coverage;
  const CoverageFn& source_coverage = sides.source_coverage;
  // Eq. 10: the Jacobian once, on the target, from six perturbed passes batched with the plain one.
  const double h_step = s.jacobian_step * reach;
  std::vector<Eigen::Matrix4f> motions = {Eigen::Matrix4f::Identity()};
  for (int i = 0; i < 6; ++i) {
    Twist xi = Twist::Zero();
    xi[i] = h_step;
    motions.push_back(Exp(xi).cast<float>());
  }
  auto [ft_all, fs] = sides.first(motions, current->cast<float>());
  const Eigen::VectorXd& ft = ft_all[0];
  Eigen::MatrixXd j(ft.size(), 6);
  for (int i = 0; i < 6; ++i) j.col(i) = (ft_all[static_cast<std::size_t>(i + 1)] - ft) / h_step;
  const double norm_t = std::max(ft.norm(), 1e-12);
  // Tokens the moving cloud covers (issue 12): a target patch whose source counterpart holds
  // under min_coverage of its member weight is occluded or missing on the source side; its
  // residual says "pull points here", never "move", and biased the solve on occluded pairs.
  // IRLS on the dense residual (issue 12): one pooled vector lets a few changed or sparsely
  // sampled patches pull the pose; Huber weights about the median covered token bound what
  // each can pull. Mask and weights follow the current pose and are held within an iteration.
  const bool weighting =
      (s.min_coverage > 0 || s.robust_scale > 0) && target_coverage && source_coverage;
  const std::vector<double> covered_t =
      weighting ? target_coverage(Eigen::Matrix4f::Identity()) : std::vector<double>();
  // Per feature entry: each token's weight (0 when left out); empty: every token counts 1.
  Eigen::VectorXd mask, root_mask;
  const Eigen::VectorXd* current_feature = &fs;
  auto make_mask = [&] {
    if (!weighting) return;
    const auto tokens = static_cast<Eigen::Index>(covered_t.size()), width = ft.size() / tokens;
    const std::vector<uint8_t> uncovered =
        s.min_coverage > 0
            ? patch::Uncovered(source_coverage(current->cast<float>()), covered_t, s.min_coverage)
            : std::vector<uint8_t>(covered_t.size(), 0);
    std::vector<double> norm(covered_t.size());
    for (Eigen::Index t = 0; t < tokens; ++t) {
      norm[static_cast<std::size_t>(t)] =
          (current_feature->segment(t * width, width) - ft.segment(t * width, width)).norm();
    }
    const std::vector<double> w = patch::RobustTokenWeights(norm, uncovered, s.robust_scale);
    mask.resize(ft.size());
    for (Eigen::Index t = 0; t < tokens; ++t)
      mask.segment(t * width, width).setConstant(w[static_cast<std::size_t>(t)]);
    root_mask = mask.cwiseSqrt();
  };
  // The weighted least-squares cost the step lowers: sum of weight x squared residual.
  auto distance = [&](const Eigen::VectorXd& f) {
    return mask.size() ? (f - ft).cwiseProduct(root_mask).norm() : (f - ft).norm();
  };
  make_mask();
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> solver;
  auto factor = [&] {
    Eigen::Matrix<double, 6, 6> h =
        mask.size() ? Eigen::Matrix<double, 6, 6>(j.transpose() * mask.asDiagonal() * j)
                    : Eigen::Matrix<double, 6, 6>(j.transpose() * j);
    h += (s.damping * h.trace() / 6.0 + 1e-12) * Eigen::Matrix<double, 6, 6>::Identity();
    solver.compute(h);
  };
  factor();
  double mismatch = distance(fs);
  if (first) r->mismatch_initial = mismatch / norm_t;
  const int done = r->iterations;
  r->converged = false;  // what the last level reports
  for (int it = 0; it < s.max_iterations; ++it) {
    if (weighting && it > 0) {
      make_mask();
      factor();
      mismatch = distance(fs);
    }
    // Eq. 11 with damping; IC-LK composes the inverse increment onto the source.
    const Eigen::VectorXd residual =
        mask.size() ? Eigen::VectorXd((fs - ft).cwiseProduct(mask)) : Eigen::VectorXd(fs - ft);
    Twist xi = solver.solve(j.transpose() * residual);
    if (xi.norm() > s.max_step * reach) xi *= s.max_step * reach / xi.norm();
    // Backtracking: the full step and its halvings; the best one that lowers the mismatch is
    // taken. All in one batch, or (soft models, trained through the solver, mostly take the
    // full step) the full step alone first and its halvings only when it fails.
    std::vector<Eigen::Matrix4d> candidates;
    int best = -1;
    double best_mismatch = mismatch;
    Eigen::VectorXd best_feature;
    auto evaluate = [&](int from, int to) {
      std::vector<Eigen::Matrix4f> as_float;
      for (int k = from; k < to; ++k) {
        candidates.push_back(Exp(-std::pow(0.5, k) * xi) * *current);
        as_float.push_back(candidates.back().cast<float>());
      }
      const auto f = source_features(as_float);
      for (std::size_t k = 0; k < f.size(); ++k) {
        const double m = distance(f[k]);
        if (m < best_mismatch) {
          best_mismatch = m;
          best = from + static_cast<int>(k);
          best_feature = f[k];
        }
      }
    };
    if (full_step_first) {
      evaluate(0, 1);
      if (best < 0 && s.backtrack > 0) evaluate(1, s.backtrack + 1);
    } else {
      evaluate(0, s.backtrack + 1);
    }
    r->iterations = done + it + 1;
    if (best < 0) {  // no step lowers the mismatch: a (local) minimum
      r->converged = true;
      break;
    }
    const double step = xi.norm() / std::pow(2.0, best);
    *current = candidates[static_cast<std::size_t>(best)];
    fs = best_feature;
    mismatch = best_mismatch;
    r->mismatch.push_back(mismatch / norm_t);
    if (step < s.min_update * reach) {
      r->converged = true;
      break;
    }
  }
  r->mismatch_final = mismatch / norm_t;
}

}  // namespace

IclkResult RegisterIclk(const model::Model& model, const cloud::PointCloud& source,
                        const cloud::PointCloud& target, const Eigen::Matrix4d& initial,
                        const IclkSettings& s) {
  patch::GroupSettings g = model.Grouping();
  if (source.size() < g.groups || target.size() < g.groups) {
    throw std::invalid_argument("registration needs at least " + std::to_string(g.groups) +
                                " points in each cloud");
  }
  const double scale = model.config().scale_m;
  const Eigen::Vector3d centre = cloud::Centroid(target);
  const patch::Points target_points = ToFrame(target, Eigen::Matrix4d::Identity(), centre, scale);
  const patch::Points source_points = ToFrame(source, initial, centre, scale);
  std::vector<uint8_t> ignored;  // tokens left out of attention (mask_uncovered models)
  // One patch set per pass: a batch of the Jacobian's seven sets streams ~16 MB of
  // intermediates through memory, one set's stay in cache (a dense 60 m tile's solve 2.1 ->
  // 1.75 s on one core, and tiles side by side then scale over cores; docs/BENCHMARKS.md).
  auto compare_one = [&](const patch::PatchSet& set) -> Eigen::VectorXd {
    return model.CompareFeatures({set}, ignored).front().cast<double>();
  };
  auto compare = [&](const std::vector<patch::PatchSet>& sets) {
    std::vector<Eigen::VectorXd> out;
    for (const auto& set : sets) out.push_back(compare_one(set));
    return out;
  };
  // A step's independent passes side by side, each thread with an OpenMP team of one.
  const unsigned fan_out = std::max(1u, s.threads);
  auto for_each = [&](std::size_t n, const std::function<void(std::size_t)>& job) {
    if (n < 2 || fan_out < 2) {
      for (std::size_t k = 0; k < n; ++k) job(k);
      return;
    }
    cloud::ParallelFor(n, fan_out, [&](std::size_t k) {
      const OneOpenMpThread one;
      job(k);
    });
  };
  IclkResult r;
  Eigen::Matrix4d current = Eigen::Matrix4d::Identity();  // network frame, on top of `initial`
  const bool anchored = model.config().centres == "anchored";
  if (!anchored) {
    // Own centres (the paper, PointNetLK): each cloud grouped once, its patches moved rigidly.
    const auto target_sets = Groupings(target_points, g, s.subsamples, s.seed);
    const auto source_sets = Groupings(source_points, g, s.subsamples, s.seed + 1);
    const FeatureFn source_features = [&](const auto& m) {
      return Features(model, source_sets, m);
    };
    RunLk({OneAfterTheOther([&](const auto& m) { return Features(model, target_sets, m); },
                            source_features),
           source_features},
          s, 1.0, true, &current, &r);
  } else if (g.grouping == patch::Grouping::kSoft) {
    // Soft anchored patches (issue 12): both sides regrouped at every evaluation, which is
    // continuous in the pose; coarse to fine when the model has levels; the radii are the
    // target's. Pool and centres grow with the tile's area over the training block's, so the
    // network sees the spacing and token density it was trained at (measured: on 60 m tiles
    // 85 % loose from 2 deg / 0.3 m against 75 % with the block's counts).
    const cloud::Bounds b = target.ComputeBounds();
    const double area = (b.max.x() - b.min.x()) * (b.max.y() - b.min.y());
    const double block = model.config().block_size_m * model.config().block_size_m;
    const double ratio = std::clamp(area / block, 0.25, 4.0);
    g.input_points =
        static_cast<std::size_t>(std::lround(static_cast<double>(g.input_points) * ratio));
    g.groups = std::min<std::size_t>(
        target.size(),
        static_cast<std::size_t>(std::lround(static_cast<double>(g.groups) * ratio)));
    const auto centres = patch::FpsCentres(target_points, g.groups);
    const auto target_levels =
        patch::SoftLevels(target_points, g.input_points, g.levels, g.soft_radius);
    const auto source_levels =
        patch::SoftLevels(source_points, g.input_points, g.levels, g.soft_radius, &target_levels);
    const int wanted = s.levels > 0 ? s.levels : model.config().solve_levels;
    const std::size_t solved =
        wanted <= 0 ? g.levels : std::min(g.levels, static_cast<std::size_t>(wanted));
    for (std::size_t l = g.levels - solved; l < g.levels; ++l) {
      const float radius = target_levels[l].radius;
      // Coverage (each token's member weight) of the last batch a pool was grouped for: the
      // solver asks for the accepted candidate's, which needs no second grouping.
      using Covered = std::vector<std::pair<Eigen::Matrix4f, std::vector<double>>>;
      auto pass = [&, radius](const patch::Points& pool, const Eigen::Matrix4f& motion,
                              std::pair<Eigen::Matrix4f, std::vector<double>>* covered) {
        const patch::PatchSet set =
            patch::SoftGroup(patch::Transformed(pool, motion), centres, g.group_size, radius);
        *covered = {motion, patch::TokenWeights(set)};
        return compare_one(set);
      };
      auto grouped = [&](const patch::Points& pool, Covered* covered) {
        return [&, covered](const std::vector<Eigen::Matrix4f>& motions) {
          std::vector<Eigen::VectorXd> out(motions.size());
          covered->assign(motions.size(), {});
          for_each(motions.size(),
                   [&](std::size_t k) { out[k] = pass(pool, motions[k], &(*covered)[k]); });
          return out;
        };
      };
      auto coverage = [&](const patch::Points& pool, const Covered* covered) {
        return [&, radius, covered](const Eigen::Matrix4f& m) {
          for (const auto& [motion, c] : *covered) {
            if (motion == m) return c;
          }
          return patch::TokenWeights(
              patch::SoftGroup(patch::Transformed(pool, m), centres, g.group_size, radius));
        };
      };
      // Models trained with uncovered tokens out of attention get the same on both sides: the
      // tokens the source covers at the level's start (held for the level, as in training).
      ignored.clear();
      if (model.config().mask_uncovered && s.min_coverage > 0) {
        const auto ct = patch::TokenWeights(
            patch::SoftGroup(target_levels[l].pool, centres, g.group_size, radius));
        const auto cs = patch::TokenWeights(
            patch::SoftGroup(patch::Transformed(source_levels[l].pool, current.cast<float>()),
                             centres, g.group_size, radius));
        ignored = patch::Uncovered(cs, ct, s.min_coverage);
      }
      Covered covered_target, covered_source;
      const patch::Points& tpool = target_levels[l].pool;
      const patch::Points& spool = source_levels[l].pool;
      auto joint = [&](const std::vector<Eigen::Matrix4f>& motions, const Eigen::Matrix4f& at) {
        std::vector<Eigen::VectorXd> out(motions.size() + 1);
        covered_target.assign(motions.size(), {});
        covered_source.assign(1, {});
        for_each(out.size(), [&](std::size_t k) {
          out[k] = k < motions.size() ? pass(tpool, motions[k], &covered_target[k])
                                      : pass(spool, at, &covered_source[0]);
        });
        Eigen::VectorXd fs = std::move(out.back());
        out.pop_back();
        return std::make_pair(std::move(out), std::move(fs));
      };
      IclkSettings level = s;
      level.backtrack = l + 1 == g.levels ? s.fine_backtrack : s.coarse_backtrack;
      // The Jacobian's step a tenth of the radius: well inside the patches' smooth range.
      RunLk({joint, grouped(spool, &covered_source), coverage(tpool, &covered_target),
             coverage(spool, &covered_source)},
            level, kSoftJacobianStepRadii * radius / s.jacobian_step, l == g.levels - solved,
            &current, &r, true);
    }
  } else {
    // Anchored KNN / msFPS / ball models regroup the whole moved source.
    const patch::PatchSet anchor = patch::Group(target_points, g);
    const patch::PatchSet fixed = patch::GroupAround(target_points, anchor.centres, g);
    const FeatureFn source_features = [&](const std::vector<Eigen::Matrix4f>& motions) {
      std::vector<patch::PatchSet> sets;
      for (const auto& m : motions)
        sets.push_back(patch::GroupAround(patch::Transformed(source_points, m), anchor.centres, g));
      return compare(sets);
    };
    const FeatureFn target_features = [&](const std::vector<Eigen::Matrix4f>& motions) {
      std::vector<patch::PatchSet> sets;
      for (const auto& m : motions) sets.push_back(MoveMembers(fixed, m));
      return compare(sets);
    };
    RunLk({OneAfterTheOther(target_features, source_features), source_features}, s, 1.0, true,
          &current, &r);
  }
  // Back to the clouds' frame: undo the scale on the translation, then the centring.
  Eigen::Matrix4d metric = current;
  metric.topRightCorner<3, 1>() *= scale;
  Eigen::Matrix4d to = Eigen::Matrix4d::Identity(), from = Eigen::Matrix4d::Identity();
  to.topRightCorner<3, 1>() = centre;
  from.topRightCorner<3, 1>() = -centre;
  r.transform = to * metric * from * initial;
  return r;
}

namespace {

class ModelSolver final : public LearnedSolver {
 public:
  explicit ModelSolver(model::Model m) : model_(std::move(m)) {}
  std::size_t MinTilePoints() const override { return model_.Grouping().input_points; }
  std::size_t MinPoints() const override { return model_.Grouping().groups; }
  IclkResult Solve(const cloud::PointCloud& source, const cloud::PointCloud& target,
                   const Eigen::Matrix4d& initial, const IclkSettings& settings) const override {
    IclkSettings s = settings;
    if (s.threads == 0) s.threads = cloud::DefaultThreads();
    const OneOpenMpThread one;
    return RegisterIclk(model_, source, target, initial, s);
  }
  // Tiles side by side, one thread each (their passes are small products that intra-op
  // threads do not speed up; docs/BENCHMARKS.md).
  std::vector<IclkResult> SolveTiles(std::size_t count, const TileMaker& make,
                                     const IclkSettings& settings, unsigned threads,
                                     const std::function<void()>& check) const override {
    if (count < 2 || threads < 2) return LearnedSolver::SolveTiles(count, make, settings, 1, check);
    IclkSettings each = settings;
    if (each.threads == 0) each.threads = 1;
    std::vector<IclkResult> out(count);
    cloud::ParallelFor(count, threads, [&](std::size_t i) {
      const OneOpenMpThread one;
      if (check) check();
      const TilePair tile = make(i);
      out[i] = RegisterIclk(model_, tile.source, tile.target, Eigen::Matrix4d::Identity(), each);
    });
    return out;
  }

 private:
  model::Model model_;
};

}  // namespace

std::shared_ptr<const LearnedSolver> MakeLearnedSolver(const model::Model& model) {
  return std::make_shared<ModelSolver>(model);
}

}  // namespace lprnet::solve
