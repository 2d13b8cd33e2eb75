#include "lprnet/model/train.h"

#include <unistd.h>

#include <Eigen/LU>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <stdexcept>

#include "lprnet/io/atomic_file.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/blocks.h"
#include "lprnet/preprocess/filters.h"
#include "lprnet/preprocess/unify.h"
#include "lprnet/sim/pairs.h"
#include "lprnet/solve/learned.h"
#include "model_impl.h"
#include "network.h"

namespace lprnet::model {
namespace {

namespace fs = std::filesystem;

// A block of the dataset: which cloud and where.
struct BlockRef {
  std::size_t cloud;
  double cx, cy;
};

struct Dataset {
  std::vector<cloud::PointCloud> clouds;  // coordinates only, metres
  std::vector<BlockRef> blocks;
  std::string summary;
};

Dataset LoadData(const std::vector<std::string>& files, const ModelConfig& c) {
  if (files.empty()) throw std::invalid_argument("training needs at least one data file");
  Dataset d;
  std::size_t points = 0;
  for (const auto& f : files) {
    io::ReadOptions o;
    o.attributes = false;
    cloud::PointCloud pc = io::ReadCloud(f, o);
    preprocess::ToMetres(pc);
    preprocess::TileSettings t;
    t.size = c.block_size_m;
    const auto tiles = preprocess::MakeTileGrid(pc.ComputeBounds(), t);
    const auto members = preprocess::AssignToTiles(pc, tiles);
    for (std::size_t k = 0; k < tiles.size(); ++k) {
      // Blocks with too few points for one network input are skipped.
      if (members[k].size() < static_cast<std::size_t>(c.input_points)) continue;
      d.blocks.push_back({d.clouds.size(), (tiles[k].xmin + tiles[k].xmax) / 2,
                          (tiles[k].ymin + tiles[k].ymax) / 2});
    }
    points += pc.size();
    d.clouds.push_back(std::move(pc));
  }
  if (d.blocks.empty()) {
    throw std::invalid_argument("no " + std::to_string(c.block_size_m) +
                                " m block of the data has " + std::to_string(c.input_points) +
                                " points; use denser data or a smaller preset");
  }
  d.summary = std::to_string(files.size()) + " files, " + std::to_string(points) + " points, " +
              std::to_string(d.blocks.size()) + " blocks of " + std::to_string(c.block_size_m) +
              " m";
  return d;
}

uint64_t Mix(uint64_t a, uint64_t b, uint64_t c) {
  uint64_t h = a * 0x9E3779B97F4A7C15ULL ^ (b + 0x632BE59BD9B4E019ULL) * 0xC2B2AE3D27D4EB4FULL;
  h ^= (c + 1) * 0x165667B19E3779F9ULL;
  h ^= h >> 31;
  return h * 0x94D049BB133111EBULL;
}

// A randomly placed, randomly rotated block in the network frame: the data of one sample.
// Everything random derives from (seed, step, item), so a resumed run draws the same samples.
patch::Points SampleBlock(const Dataset& d, const ModelConfig& c, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int attempt = 0;; ++attempt) {
    const BlockRef& b =
        d.blocks[std::uniform_int_distribution<std::size_t>(0, d.blocks.size() - 1)(rng)];
    const double jitter = attempt < 4 ? 0.25 * c.block_size_m : 0.0;
    const double cx = b.cx + (2 * u(rng) - 1) * jitter, cy = b.cy + (2 * u(rng) - 1) * jitter;
    const auto idx = PointsInSquare(d.clouds[b.cloud], cx, cy, c.block_size_m);
    if (idx.size() < static_cast<std::size_t>(c.input_points) && attempt < 8) continue;
    Eigen::Vector3d origin = MeanOf(d.clouds[b.cloud], idx);
    origin.x() = cx;
    origin.y() = cy;
    patch::Points pts = ToNetworkFrame(d.clouds[b.cloud], idx, origin, c.scale_m);
    // Random rotation augmentation: any heading, and a small tilt as aerial data allow.
    const Eigen::Matrix3f r =
        AxisAngle(Eigen::Vector3f::UnitZ(), static_cast<float>(2 * M_PI * u(rng))) *
        AxisAngle(Eigen::Vector3f(std::cos(7 * u(rng)), std::sin(7 * u(rng)), 0),
                  static_cast<float>((5.0 * M_PI / 180) * u(rng)));
    for (auto& p : pts) p = r * p;
    return pts;
  }
}

torch::Tensor MatrixTensor(const std::vector<Eigen::Matrix4f>& m) {
  torch::Tensor t = torch::empty({static_cast<int64_t>(m.size()), 4, 4});
  auto a = t.accessor<float, 3>();
  for (std::size_t i = 0; i < m.size(); ++i) {
    for (int r = 0; r < 4; ++r) {
      for (int k = 0; k < 4; ++k) a[static_cast<int64_t>(i)][r][k] = m[i](r, k);
    }
  }
  return t;
}

Eigen::Matrix4f RandomPose(std::mt19937_64& rng, double max_deg, double max_shift) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<float> n(0.0f, 1.0f);
  Eigen::Vector3f axis(n(rng), n(rng), n(rng)), dir(n(rng), n(rng), n(rng));
  Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
  m.topLeftCorner<3, 3>() = AxisAngle(axis, static_cast<float>(max_deg * M_PI / 180 * u(rng)));
  m.topRightCorner<3, 1>() = dir.normalized() * static_cast<float>(max_shift * u(rng));
  return m;
}

// Unrolled IC-LK through the network (PointNetLK / FMR semi-supervised style): the Jacobian
// from six perturbed passes of the target (one batch with the plain pass), then K damped
// Gauss-Newton steps on the source; loss = mean over steps of ||g_k g_true^-1 - I|| with the
// translation part weighted, plus agreement of both views' features at the true pose.
torch::Tensor PoseLoss(detail::LprNet& net, const detail::Batch& target,
                       const detail::Batch& source, const torch::Tensor& g_true,
                       const TrainSettings& s) {
  const int64_t b = target.centres.size(0);
  constexpr float kStep = 0.02f;  // finite-difference twist (rad / network units)
  std::vector<detail::Batch> parts = {target};
  const torch::Tensor basis = torch::eye(6) * kStep;
  const torch::Tensor perturb = detail::Se3Exp(basis);  // (6, 4, 4)
  for (int i = 0; i < 6; ++i) {
    const torch::Tensor r = perturb[i].slice(0, 0, 3).slice(1, 0, 3).unsqueeze(0).expand({b, 3, 3});
    const torch::Tensor t = perturb[i].slice(0, 0, 3).select(1, 3).unsqueeze(0).expand({b, 3});
    parts.push_back(detail::MoveBatch(target, r, t));
  }
  const torch::Tensor all = net->Feature(detail::Cat(parts));  // (7B, D)
  const torch::Tensor ft = all.slice(0, 0, b);
  std::vector<torch::Tensor> cols;
  for (int i = 0; i < 6; ++i) cols.push_back((all.slice(0, (i + 1) * b, (i + 2) * b) - ft) / kStep);
  const torch::Tensor j = torch::stack(cols, 2).to(torch::kDouble);  // (B, D, 6)
  const torch::Tensor jtj = torch::bmm(j.transpose(1, 2), j);
  const torch::Tensor trace = jtj.diagonal(0, 1, 2).sum(1).view({b, 1, 1});
  const torch::Tensor h = jtj + 1e-2 * trace / 6 * torch::eye(6, torch::kDouble).unsqueeze(0);
  const torch::Tensor g_true_inv = torch::inverse(g_true);
  const torch::Tensor eye4 = torch::eye(4).unsqueeze(0);
  torch::Tensor g = torch::eye(4).unsqueeze(0).repeat({b, 1, 1});
  torch::Tensor loss = torch::zeros({});
  for (int k = 0; k < *s.unroll_steps; ++k) {
    const detail::Batch moved =
        detail::MoveBatch(source, g.slice(1, 0, 3).slice(2, 0, 3), g.slice(1, 0, 3).select(2, 3));
    const torch::Tensor residual = (net->Feature(moved) - ft).to(torch::kDouble);  // (B, D)
    torch::Tensor xi =
        torch::linalg::solve(h, torch::bmm(j.transpose(1, 2), residual.unsqueeze(2)), true)
            .squeeze(2)
            .to(torch::kFloat);
    // A step never exceeds unit length: keeps early, poorly conditioned steps bounded.
    xi = xi / torch::clamp_min(xi.norm(2, 1, true), 1.0);
    g = torch::bmm(detail::Se3Exp(-xi), g);
    const torch::Tensor d = torch::bmm(g, g_true_inv) - eye4;
    const torch::Tensor rot = d.slice(1, 0, 3).slice(2, 0, 3).pow(2).sum({1, 2});
    const torch::Tensor trans = d.slice(1, 0, 3).select(2, 3).pow(2).sum(1);
    loss = loss +
           torch::sqrt(rot + s.translation_weight * s.translation_weight * trans + 1e-12).mean();
  }
  loss = loss / *s.unroll_steps;
  const detail::Batch aligned = detail::MoveBatch(source, g_true.slice(1, 0, 3).slice(2, 0, 3),
                                                  g_true.slice(1, 0, 3).select(2, 3));
  const torch::Tensor fa = net->Feature(aligned);
  const torch::Tensor agreement = ((fa - ft).pow(2).sum(1) / (ft.pow(2).sum(1) + 1e-6)).mean();
  return loss + s.agreement_weight * agreement;
}

struct Checkpoint {
  fs::path dir;
  explicit Checkpoint(const std::string& out) : dir(out + ".checkpoint") {}

  void Save(const detail::LprNet& net, torch::optim::AdamW& opt,
            const nlohmann::json& state) const {
    const fs::path temp = dir.string() + ".tmp-" + std::to_string(::getpid());
    fs::remove_all(temp);
    fs::create_directories(temp);
    // In memory first, then written with checks and fsync (torch's own file writer ends the
    // process from a destructor when the disk fills).
    try {
      std::ostringstream weights, optimizer;
      torch::save(net, weights);
      torch::save(opt, optimizer);
      io::WriteFileAtomically((temp / "weights.pt").string(), weights.str());
      io::WriteFileAtomically((temp / "optimizer.pt").string(), optimizer.str());
      io::WriteFileAtomically((temp / "state.json").string(), state.dump(2));
    } catch (...) {
      fs::remove_all(temp);
      throw;
    }
    const fs::path old = dir.string() + ".old";
    fs::remove_all(old);
    if (fs::exists(dir)) fs::rename(dir, old);
    fs::rename(temp, dir);
    fs::remove_all(old);
  }
};

std::string NowIso() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

}  // namespace

namespace {

// The anchor objective (issue 12): the second view regrouped around the first view's centres
// at the true pose (identity: both views are of one block) and at `anchor_negatives` drawn
// offsets: shifts up to 2 m in any direction, or rotations up to 20 degrees about the block
// centre. Self-supervised: the trainer draws the offsets, no ground truth is used.
// Two views of a block (independent subsamples, noise, occlusion). A view of a sparse edge
// block can lose most of it to the occlusion disc; such a view is drawn again (then the block
// itself is used) so every item has its full set of patches.
std::pair<patch::Points, patch::Points> TwoViews(const patch::Points& block,
                                                 const ModelConfig& config,
                                                 const patch::GroupSettings& grouping,
                                                 const TrainSettings& s, std::mt19937_64& rng) {
  ViewSettings vs;
  vs.noise_m = *s.view_noise_m;
  vs.occlusion_max = *s.view_occlusion_max;
  auto view = [&] {
    const std::size_t least = 2 * std::max(grouping.groups, grouping.group_size);
    for (int attempt = 0; attempt < 4; ++attempt) {
      patch::Points v = MakeView(block, config.scale_m, vs, rng());
      if (v.size() >= least) return v;
    }
    return block;
  };
  patch::Points a = view();
  patch::Points b = view();
  return {std::move(a), std::move(b)};
}

// One soft level of two views, drawn per sample: both pools, the first view's centres and
// its radius (the second view's pool takes the first's radius, as the solver does).
struct SoftPair {
  patch::Points pool_a, pool_b;
  std::vector<Eigen::Vector3f> centres;
  float radius = 0;
};

SoftPair DrawSoftPair(const patch::Points& a, const patch::Points& b,
                      const patch::GroupSettings& grouping, std::mt19937_64& rng) {
  const auto levels_a =
      patch::SoftLevels(a, grouping.input_points, grouping.levels, grouping.soft_radius);
  const auto levels_b =
      patch::SoftLevels(b, grouping.input_points, grouping.levels, grouping.soft_radius, &levels_a);
  std::size_t level = 0;
  if (grouping.levels > 1)
    level = std::uniform_int_distribution<std::size_t>(0, grouping.levels - 1)(rng);
  return {levels_a[level].pool, levels_b[level].pool, patch::FpsCentres(a, grouping.groups),
          levels_a[level].radius};
}

void AnchorCandidates(const patch::Points& block, const ModelConfig& config,
                      const patch::GroupSettings& grouping, const TrainSettings& s,
                      std::mt19937_64& rng, std::vector<patch::PatchSet>* anchors,
                      std::vector<patch::PatchSet>* candidates) {
  const auto [a, b] = TwoViews(block, config, grouping, s, rng);
  const bool soft = grouping.grouping == patch::Grouping::kSoft;
  patch::Points pool_b;
  float radius = 0;
  if (soft) {
    // Soft patches: one level drawn per sample; offsets in units of its radius (rotations as
    // the same displacement at half the block's size), the same contrast at every level.
    SoftPair pair = DrawSoftPair(a, b, grouping, rng);
    radius = pair.radius;
    anchors->push_back(patch::SoftGroup(pair.pool_a, pair.centres, grouping.group_size, radius));
    pool_b = std::move(pair.pool_b);
  } else {
    anchors->push_back(patch::Group(a, grouping));
  }
  std::uniform_real_distribution<float> u(0, 1);
  std::normal_distribution<float> normal(0, 1);
  for (int k = 0; k <= s.anchor_negatives; ++k) {
    Eigen::Matrix3f r = Eigen::Matrix3f::Identity();
    Eigen::Vector3f t = Eigen::Vector3f::Zero();
    const Eigen::Vector3f dir = Eigen::Vector3f(normal(rng), normal(rng), normal(rng)).normalized();
    // Log-uniform sizes: as many offsets near the true pose as far from it, so the contrast
    // also separates zero from its neighbourhood.
    auto log_uniform = [&](double lo, double hi) { return lo * std::pow(hi / lo, u(rng)); };
    if (soft && k > 0) {
      const double reach = log_uniform(0.02, 1.0) * radius;
      if (k % 2 == 1) {
        t = dir * static_cast<float>(reach);
      } else {
        r = AxisAngle(dir, static_cast<float>(reach * 2 * config.scale_m / config.block_size_m));
      }
    } else if (k > 0 && k % 2 == 1) {
      t = dir * static_cast<float>(log_uniform(s.anchor_min_shift_m, 2.0) / config.scale_m);
    } else if (k > 0) {
      r = AxisAngle(dir,
                    static_cast<float>(log_uniform(s.anchor_min_rotation_deg, 20.0) * M_PI / 180));
    }
    Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
    m.topLeftCorner<3, 3>() = r;
    m.topRightCorner<3, 1>() = t;
    candidates->push_back(
        soft ? patch::SoftGroup(patch::Transformed(pool_b, m), anchors->back().centres,
                                grouping.group_size, radius)
             : patch::GroupAround(patch::Transformed(b, m), anchors->back().centres, grouping));
  }
}

// InfoNCE over the candidates' per-token mismatch with the anchor view, each relative to the
// mean over the candidates (scale-free), asking the true pose (candidate 0) to be the least.
torch::Tensor AnchorLoss(detail::LprNet& net, const detail::Batch& anchors,
                         const detail::Batch& candidates) {
  const int64_t n = anchors.centres.size(0);
  const torch::Tensor all = net->Tokens(detail::Cat({anchors, candidates}));  // (n + nK, G, W)
  const torch::Tensor a = all.slice(0, 0, n);
  const torch::Tensor c = all.slice(0, n).reshape({n, -1, a.size(1), a.size(2)});
  const torch::Tensor m = (c - a.unsqueeze(1)).pow(2).sum(-1).mean(-1);  // (n, K + 1)
  const torch::Tensor logits = -10.0 * m / (m.mean(1, true).detach() + 1e-6);
  return (torch::logsumexp(logits, 1) - logits.select(1, 0)).mean();
}

// A photogrammetry-like view of a block (issue 12: the surface model a user registers against
// LiDAR): new samples of its top surface by the bench's own simulators, the surface protocol
// or the hetero one in turn, with no misalignment.
patch::Points SurfaceView(const patch::Points& block, const ModelConfig& config,
                          std::mt19937_64& rng) {
  cloud::PointCloud metres;
  metres.xyz.reserve(block.size());
  for (const auto& p : block) metres.xyz.push_back(p.cast<double>() * config.scale_m);
  sim::SimulatedPair pair;
  const uint64_t seed = rng();
  if (seed % 2 == 0) {
    sim::SurfaceProtocol protocol;
    protocol.misalignment = {0.0, 0.0, 0.0};
    pair = sim::SimulateSurface(metres, seed, protocol);
  } else {
    sim::HeteroProtocol protocol;
    protocol.misalignment = {0.0, 0.0, 0.0};
    pair = sim::SimulateHetero(metres, seed, protocol);
  }
  patch::Points out;
  out.reserve(pair.source.size());
  for (const auto& p : pair.source.xyz) out.push_back((p / config.scale_m).cast<float>());
  return out;
}

// What a camera sees of a LiDAR view (network frame): its highest point per `cell_m` column,
// the reference the solver gives a surface model. A view too sparse to keep a block's worth of
// points stays whole.
patch::Points UpperSurfaceView(const patch::Points& view, const ModelConfig& config,
                               double cell_m) {
  cloud::PointCloud metres;
  metres.xyz.reserve(view.size());
  for (const auto& p : view) metres.xyz.push_back(p.cast<double>() * config.scale_m);
  const cloud::PointCloud top = preprocess::UpperSurface(metres, cell_m);
  if (top.size() < 2 * static_cast<std::size_t>(std::max(config.groups, config.group_size)))
    return view;
  patch::Points out;
  out.reserve(top.size());
  for (const auto& p : top.xyz) out.push_back((p / config.scale_m).cast<float>());
  return out;
}

// The lk objective (issue 12): soft anchored patches trained through the solver they serve,
// as PointNetLK trains its feature through unrolled IC-LK. An item is a misaligned pair of
// views (the trainer draws the misalignment: self-supervised). The target's Jacobian comes
// from six perturbed regroupings at the solver's step (a tenth of the radius), then
// `unroll_steps` damped Gauss-Newton steps regroup the source at the current estimate. The
// estimate is detached between steps (truncated backpropagation: membership is a fixed
// gather per step); the loss is the pose error after every step, in patch radii.
struct LkItem {
  SoftPair pair;                                        // pool_b misaligned by `truth`
  Eigen::Matrix4f truth = Eigen::Matrix4f::Identity();  // aligned second view -> misaligned
};

LkItem DrawLkItem(const patch::Points& block, const ModelConfig& config,
                  const patch::GroupSettings& grouping, const TrainSettings& s,
                  std::mt19937_64& rng) {
  auto [a, b] = TwoViews(block, config, grouping, s, rng);
  if (std::uniform_real_distribution<double>(0, 1)(rng) < *s.lk_surface_share) {
    b = SurfaceView(block, config, rng);
    if (*s.lk_surface_reference_m > 0) a = UpperSurfaceView(a, config, *s.lk_surface_reference_m);
  }
  LkItem item{DrawSoftPair(a, b, grouping, rng)};
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<float> normal(0, 1);
  auto dir = [&] { return Eigen::Vector3f(normal(rng), normal(rng), normal(rng)).normalized(); };
  // Log-uniform 0.02-lk_reach radii, a rotation of the same displacement at half the block's
  // size: as many starts near the truth (the precision asked for) as at the patches' reach.
  auto reach = [&] {
    return static_cast<float>(0.02 * std::pow(*s.lk_reach / 0.02, u(rng))) * item.pair.radius;
  };
  const auto half_block = static_cast<float>(config.block_size_m / (2 * config.scale_m));
  item.truth.topLeftCorner<3, 3>() = AxisAngle(dir(), reach() / half_block);
  item.truth.topRightCorner<3, 1>() = dir() * reach();
  item.pair.pool_b = patch::Transformed(item.pair.pool_b, item.truth);
  return item;
}

Eigen::Matrix4f ToMatrix(const torch::Tensor& m) {
  const torch::Tensor c = m.detach().to(torch::kFloat).contiguous();
  Eigen::Matrix4f out;
  for (int r = 0; r < 4; ++r) {
    for (int k = 0; k < 4; ++k) out(r, k) = c[r][k].item<float>();
  }
  return out;
}

torch::Tensor LkLoss(detail::LprNet& net, const std::vector<LkItem>& items,
                     const ModelConfig& config, const patch::GroupSettings& grouping,
                     const TrainSettings& s) {
  const auto n = static_cast<int64_t>(items.size());
  // The solver's own step, damping and step clamp (RegisterIclk, soft branch).
  const solve::IclkSettings iclk;
  std::vector<patch::PatchSet> jacobian_sets;
  std::vector<Eigen::Matrix4f> truths;
  torch::Tensor step = torch::empty({n, 1, 1}, torch::kDouble);
  torch::Tensor radius = torch::empty({n}), limit = torch::empty({n, 1});
  for (int64_t i = 0; i < n; ++i) {
    const SoftPair& p = items[static_cast<std::size_t>(i)].pair;
    const auto h = static_cast<float>(solve::kSoftJacobianStepRadii * p.radius);
    step[i][0][0] = h;
    radius[i] = p.radius;
    limit[i][0] = static_cast<float>(iclk.max_step * h / iclk.jacobian_step);
    truths.push_back(items[static_cast<std::size_t>(i)].truth);
    jacobian_sets.push_back(patch::SoftGroup(p.pool_a, p.centres, grouping.group_size, p.radius));
    const torch::Tensor perturb = detail::Se3Exp(torch::eye(6) * h);
    for (int k = 0; k < 6; ++k) {
      jacobian_sets.push_back(patch::SoftGroup(patch::Transformed(p.pool_a, ToMatrix(perturb[k])),
                                               p.centres, grouping.group_size, p.radius));
    }
  }
  // The reference side's coverage (each token's member weight), for the solver's masks.
  const auto tokens = static_cast<int64_t>(jacobian_sets[0].groups);
  std::vector<std::vector<double>> covered_t;
  for (int64_t i = 0; i < n; ++i)
    covered_t.push_back(patch::TokenWeights(jacobian_sets[static_cast<std::size_t>(7 * i)]));
  // mask_uncovered models: the tokens the moving view covers at the drawn start, out of
  // attention on both sides for every step (the solver holds them for a level).
  torch::Tensor ignored;
  if (config.mask_uncovered) {
    std::vector<uint8_t> flags;
    for (int64_t i = 0; i < n; ++i) {
      const SoftPair& p = items[static_cast<std::size_t>(i)].pair;
      const auto cs =
          patch::TokenWeights(patch::SoftGroup(p.pool_b, p.centres, grouping.group_size, p.radius));
      const auto uncovered =
          patch::Uncovered(cs, covered_t[static_cast<std::size_t>(i)], s.lk_coverage);
      flags.insert(flags.end(), uncovered.begin(), uncovered.end());
    }
    ignored = torch::from_blob(flags.data(), {n, tokens}, torch::kUInt8).to(torch::kBool);
  }
  detail::Batch jacobian_batch = detail::ToBatch(jacobian_sets);
  if (ignored.defined()) jacobian_batch.ignored = ignored.repeat_interleave(7, 0);
  const torch::Tensor f =
      net->Tokens(jacobian_batch).flatten(1).view({n, 7, -1}).to(torch::kDouble);
  const torch::Tensor ft = f.select(1, 0);                                              // (n, D)
  const torch::Tensor j = (f.slice(1, 1, 7) - ft.unsqueeze(1)).transpose(1, 2) / step;  // (n, D, 6)
  // Damped normal equations of the tokens a mask keeps (all when it is empty).
  auto normal = [&](const torch::Tensor& mask) {
    const torch::Tensor jm = mask.defined() ? j * mask.unsqueeze(2) : j;
    const torch::Tensor jtj = torch::bmm(jm.transpose(1, 2), jm);
    const torch::Tensor trace = jtj.diagonal(0, 1, 2).sum(1).view({n, 1, 1});
    // An item whose moving view covers no token any more has nothing to solve: identity
    // equations (a zero step) instead of a singular system; every other item is untouched.
    const torch::Tensor nothing = (trace <= 0).to(torch::kDouble);
    return std::make_pair(jm, jtj + (iclk.damping * trace / 6 + nothing) *
                                        torch::eye(6, torch::kDouble).unsqueeze(0));
  };
  const int64_t width = ft.size(1) / tokens;
  const auto [j_all, h_all] = normal(torch::Tensor());
  const torch::Tensor truth = MatrixTensor(truths);
  const torch::Tensor eye4 = torch::eye(4).unsqueeze(0);
  const auto half_block = static_cast<float>(config.block_size_m / (2 * config.scale_m));
  torch::Tensor estimate = eye4.repeat({n, 1, 1});
  torch::Tensor loss = torch::zeros({});
  for (int k = 0; k < *s.unroll_steps; ++k) {
    std::vector<patch::PatchSet> sources;
    for (int64_t i = 0; i < n; ++i) {
      const SoftPair& p = items[static_cast<std::size_t>(i)].pair;
      sources.push_back(patch::SoftGroup(patch::Transformed(p.pool_b, ToMatrix(estimate[i])),
                                         p.centres, grouping.group_size, p.radius));
    }
    detail::Batch source_batch = detail::ToBatch(sources);
    source_batch.ignored = ignored;
    const torch::Tensor fs = net->Tokens(source_batch).flatten(1).to(torch::kDouble);
    torch::Tensor jm = j_all, h = h_all, residual = fs - ft;
    if (s.lk_coverage > 0 || *s.lk_robust_scale > 0) {
      // Per token: 1 or 0 for the coverage mask, times the solver's robust weight (Huber
      // about the median covered token's residual norm, IclkSettings::robust_scale), from the
      // detached residual; its square root scales the rows, so the step is the weighted one.
      std::vector<double> kept;  // per token, widened to its feature entries below
      const torch::Tensor norms =
          residual.detach().view({n, tokens, width}).norm(2, 2).contiguous();
      for (int64_t i = 0; i < n; ++i) {
        const auto uncovered =
            s.lk_coverage > 0
                ? patch::Uncovered(patch::TokenWeights(sources[static_cast<std::size_t>(i)]),
                                   covered_t[static_cast<std::size_t>(i)], s.lk_coverage)
                : std::vector<uint8_t>(static_cast<std::size_t>(tokens), 0);
        const double* row = norms[i].data_ptr<double>();
        for (const double w : patch::RobustTokenWeights(std::vector<double>(row, row + tokens),
                                                        uncovered, *s.lk_robust_scale))
          kept.push_back(std::sqrt(w));
      }
      const torch::Tensor mask = torch::from_blob(kept.data(), {n, tokens, 1}, torch::kDouble)
                                     .expand({n, tokens, width})
                                     .reshape({n, tokens * width});
      std::tie(jm, h) = normal(mask);
      residual = residual * mask;
    }
    torch::Tensor xi =
        torch::linalg::solve(h, torch::bmm(jm.transpose(1, 2), residual.unsqueeze(2)), true)
            .squeeze(2)
            .to(torch::kFloat);
    xi = xi / torch::clamp_min(xi.norm(2, 1, true) / limit, 1.0);
    estimate = torch::bmm(detail::Se3Exp(-xi), estimate.detach());
    const torch::Tensor d = torch::bmm(estimate, truth) - eye4;
    const torch::Tensor rot = d.slice(1, 0, 3).slice(2, 0, 3).pow(2).sum({1, 2});
    const torch::Tensor trans = d.slice(1, 0, 3).select(2, 3).pow(2).sum(1);
    loss = loss + (torch::sqrt(rot * half_block * half_block + trans + 1e-12) / radius).mean();
  }
  return loss / *s.unroll_steps;
}

// The preset with the ablation switches applied (checked by Validate).
ModelConfig FreshConfig(const TrainSettings& s) {
  ModelConfig c = ModelConfig::Preset(s.preset);
  if (!s.grouping.empty()) c.grouping = s.grouping;
  if (s.ball_radius_m > 0) c.ball_radius_m = s.ball_radius_m;
  if (s.input_points > 0) c.input_points = s.input_points;
  if (s.groups > 0) c.groups = s.groups;
  if (s.group_size > 0) c.group_size = s.group_size;
  if (s.embed_dim > 0) c.embed_dim = s.embed_dim;
  if (s.levels > 0) c.levels = s.levels;
  if (s.solve_levels > 0) c.solve_levels = s.solve_levels;
  if (!s.embedding.empty()) c.embedding = s.embedding;
  if (!s.integrator.empty()) c.integrator = s.integrator;
  if (!s.centres.empty()) c.centres = s.centres;
  c.mask_uncovered = s.lk_mask_attention;
  c.Validate();
  return c;
}

}  // namespace

std::string ObjectiveMismatch(const ModelConfig& config, const std::string& objective) {
  if (objective != "mae" && objective != "pose" && objective != "mae+pose" &&
      objective != "anchor" && objective != "mae+anchor" && objective != "lk") {
    return "objective must be mae, pose, mae+pose, anchor, mae+anchor or lk";
  }
  const bool anchor = objective.find("anchor") != std::string::npos;
  if (objective.find("pose") != std::string::npos && config.centres == "anchored") {
    return "the pose objective moves self-centred patches; an anchored model trains with the "
           "anchor or lk objective";
  }
  if (config.grouping == "soft" && objective != "anchor" && objective != "lk")
    return "soft patches train with the anchor or lk objectives only";
  if (objective == "lk" && config.grouping != "soft")
    return "the lk objective trains soft anchored models (--centres anchored --grouping soft)";
  if (anchor && config.centres != "anchored")
    return "the anchor objective trains anchored models (--centres anchored for a fresh model)";
  return "";
}

namespace {

// A fine-tune continues the recipe its model was trained with unless the settings name
// another: fine-tuning a soft model with the pose objective fails, and with lk but other unrolled
// steps or surface share it would train what the model was not.
TrainSettings WithRecipe(TrainSettings s, const ModelMetadata* base) {
  if (s.objective.empty())
    s.objective = base && !base->objective.empty() ? base->objective : "pose";
  if (!s.unroll_steps) s.unroll_steps = base && base->unroll_steps > 0 ? base->unroll_steps : 4;
  if (!s.lk_surface_share) {
    s.lk_surface_share = base && base->lk_surface_share >= 0 ? base->lk_surface_share : 0.0;
  }
  // Models that record no reference compared their surface views with the whole LiDAR view.
  if (!s.lk_surface_reference_m) {
    s.lk_surface_reference_m = !base                              ? 0.5
                               : base->lk_surface_reference_m > 0 ? base->lk_surface_reference_m
                                                                  : 0.0;
  }
  if (!s.lk_reach) s.lk_reach = base && base->lk_reach > 0 ? base->lk_reach : 1.0;
  if (s.learning_rate == 0) s.learning_rate = base ? 1e-4 : 1e-3;
  if (!s.lk_robust_scale)
    s.lk_robust_scale = base && base->lk_robust_scale > 0 ? base->lk_robust_scale : 0.0;
  // The views of before session 17 where none are recorded.
  if (!s.view_noise_m) s.view_noise_m = base && base->view_noise_m >= 0 ? base->view_noise_m : 0.03;
  if (!s.view_occlusion_max) {
    s.view_occlusion_max = base && base->view_occlusion_max >= 0 ? base->view_occlusion_max : 0.2;
  }
  return s;
}

}  // namespace

TrainResult Train(const TrainSettings& requested) {
  Model model = requested.init.empty() ? Model::Create(FreshConfig(requested), requested.seed)
                                       : Model::Load(requested.init);
  const TrainSettings s =
      WithRecipe(requested, requested.init.empty() ? nullptr : &model.metadata());
  if (const std::string why = ObjectiveMismatch(model.config(), s.objective); !why.empty())
    throw std::invalid_argument(why);
  // Each unrolled step holds a batch of network activations for the backward pass.
  if (*s.unroll_steps > 32) throw std::invalid_argument("unroll steps must be at most 32");
  if (!(*s.lk_reach > 0 && *s.lk_reach <= 10) ||
      !(*s.lk_surface_share >= 0 && *s.lk_surface_share <= 1) ||
      !(*s.lk_surface_reference_m >= 0 && *s.lk_surface_reference_m <= 5) ||
      !(s.lk_coverage >= 0 && s.lk_coverage < 1) ||
      !(*s.lk_robust_scale >= 0 && *s.lk_robust_scale <= 10)) {
    throw std::invalid_argument(
        "lk reach must be in (0, 10] radii, the surface share in [0, 1], the surface reference's "
        "cell in [0, 5] m, the coverage in [0, 1) and the robust scale in [0, 10]");
  }
  if (!(*s.view_noise_m >= 0 && *s.view_noise_m <= 1) ||
      !(*s.view_occlusion_max >= 0 && *s.view_occlusion_max <= 0.9)) {
    throw std::invalid_argument("view noise must be in [0, 1] m and view occlusion in [0, 0.9]");
  }
  if (s.lk_mask_attention && (s.objective != "lk" || !(s.lk_coverage > 0) || !s.init.empty())) {
    throw std::invalid_argument(
        "--lk-mask-attention needs the lk objective, a coverage above 0 and a fresh model");
  }
  if (s.out.empty()) throw std::invalid_argument("training needs an output directory");
  if (s.batch < 1 || s.epochs < 1 || !(s.learning_rate > 0) || *s.unroll_steps < 1) {
    throw std::invalid_argument("batch, epochs, unroll steps and learning rate must be positive");
  }
  const ModelConfig& config = model.config();
  if (s.objective == "lk" && config.mask_uncovered && !(s.lk_coverage > 0)) {
    throw std::invalid_argument(
        "the model keeps uncovered tokens out of attention: lk training needs a coverage above 0");
  }
  const Dataset data = LoadData(s.data, config);
  const long per_epoch = std::max<long>(1, static_cast<long>(data.blocks.size()) / s.batch);
  const long total = s.steps > 0 ? s.steps : per_epoch * s.epochs;
  const int epochs = static_cast<int>((total + per_epoch - 1) / per_epoch);
  detail::LprNet& net = model.impl().net;
  net->train();
  torch::optim::AdamW opt(net->parameters(),
                          torch::optim::AdamWOptions(s.learning_rate).weight_decay(s.weight_decay));
  const Checkpoint checkpoint(s.out);
  long start = 0;
  std::vector<double> first, last;
  if (s.resume && fs::exists(checkpoint.dir / "state.json")) {
    nlohmann::json state;
    std::ifstream(checkpoint.dir / "state.json") >> state;
    if (state.value("total", 0L) != total || state.value("seed", 0ULL) != s.seed ||
        state.value("objective", "") != s.objective) {
      throw std::invalid_argument(
          "--resume: the checkpoint was made with other settings (steps, seed or "
          "objective); run again with the same ones");
    }
    torch::load(net, (checkpoint.dir / "weights.pt").string());
    torch::load(opt, (checkpoint.dir / "optimizer.pt").string());
    start = state["step"].get<long>();
    first = state["first"].get<std::vector<double>>();
    last = state["last"].get<std::vector<double>>();
  }
  const patch::GroupSettings grouping = model.Grouping();
  patch::MaskSettings mask_settings;
  mask_settings.ratio = config.mask_ratio;
  mask_settings.block_share = config.block_mask_share;
  const auto t0 = std::chrono::steady_clock::now();
  TrainResult result;
  result.blocks = static_cast<long>(data.blocks.size());
  result.out = s.out;
  result.objective = s.objective;
  const bool use_anchor = s.objective.find("anchor") != std::string::npos;
  const bool use_mae = s.objective.find("mae") != std::string::npos;
  const bool use_pose = s.objective.find("pose") != std::string::npos;
  const bool use_lk = s.objective == "lk";
  auto save_checkpoint = [&](long at) {
    checkpoint.Save(net, opt,
                    {{"step", at},
                     {"total", total},
                     {"seed", s.seed},
                     {"objective", s.objective},
                     {"first", first},
                     {"last", last}});
  };
  auto cancelled = [&] { return s.cancel && s.cancel->load(); };
  const int micro = std::clamp(s.micro_batch, 1, s.batch);
  for (long step = start; step < total; ++step) {
    if (cancelled()) {
      result.cancelled = true;
      save_checkpoint(step);
      result.steps = step;
      return result;
    }
    const double lr =
        s.learning_rate * 0.5 * (1 + std::cos(M_PI * static_cast<double>(step) / total));
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    // Gradients accumulate over micro-batches: both losses are means of per-item terms (the
    // network has LayerNorm only, no batch statistics), so the step equals one pass over the
    // whole batch, memory follows the micro-batch, and cancellation is seen between them
    // instead of after a whole step (~11 s at batch 64 with the paper preset).
    opt.zero_grad();
    double value = 0;
    for (int from = 0; from < s.batch; from += micro) {
      if (from > 0 && cancelled()) {
        opt.zero_grad();  // the unfinished step leaves no trace: the checkpoint is at its start
        result.cancelled = true;
        save_checkpoint(step);
        result.steps = step;
        return result;
      }
      const int n = std::min(micro, s.batch - from);
      std::vector<patch::PatchSet> views_a, views_b;
      std::vector<Eigen::Matrix4f> truths;
      std::vector<std::vector<bool>> masks;
      std::vector<patch::PatchSet> anchors, candidates;
      std::vector<LkItem> lk_items;
      for (int item = from; item < from + n; ++item) {
        std::mt19937_64 rng(Mix(s.seed, static_cast<uint64_t>(step), static_cast<uint64_t>(item)));
        const patch::Points block = SampleBlock(data, config, rng);
        if (use_mae) {
          views_a.push_back(patch::Group(block, grouping));
          masks.push_back(patch::HybridMask(views_a.back(), mask_settings, rng()));
        }
        if (use_pose) {
          const ViewSettings vs;
          const patch::PatchSet a =
              patch::Group(MakeView(block, config.scale_m, vs, rng()), grouping);
          const patch::PatchSet b =
              patch::Group(MakeView(block, config.scale_m, vs, rng()), grouping);
          const Eigen::Matrix4f g =
              RandomPose(rng, s.max_rotation_deg, s.max_translation_m / config.scale_m);
          const Eigen::Matrix4f gi = g.inverse();
          views_b.push_back(patch::Move(b, gi.topLeftCorner<3, 3>(), gi.topRightCorner<3, 1>()));
          views_b.push_back(a);  // stored pairwise: source, target
          truths.push_back(g);
        }
        if (use_anchor) AnchorCandidates(block, config, grouping, s, rng, &anchors, &candidates);
        if (use_lk) lk_items.push_back(DrawLkItem(block, config, grouping, s, rng));
      }
      torch::Tensor loss = torch::zeros({});
      if (use_mae) {
        torch::Tensor mask = torch::zeros({n, config.groups}, torch::kBool);
        for (int i = 0; i < n; ++i) {
          for (int g = 0; g < config.groups; ++g)
            mask[i][g] = static_cast<bool>(masks[i][static_cast<std::size_t>(g)]);
        }
        loss =
            loss + (use_pose ? s.mae_weight : 1.0) * net->MaeLoss(detail::ToBatch(views_a), mask);
      }
      if (use_pose) {
        std::vector<patch::PatchSet> sources, targets;
        for (std::size_t i = 0; i < views_b.size(); i += 2) {
          sources.push_back(views_b[i]);
          targets.push_back(views_b[i + 1]);
        }
        loss = loss + (use_mae ? s.pose_weight : 1.0) * PoseLoss(net, detail::ToBatch(targets),
                                                                 detail::ToBatch(sources),
                                                                 MatrixTensor(truths), s);
      }
      if (use_anchor) {
        loss = loss + (use_mae ? s.pose_weight : 1.0) *
                          AnchorLoss(net, detail::ToBatch(anchors), detail::ToBatch(candidates));
      }
      if (use_lk) loss = loss + LkLoss(net, lk_items, config, grouping, s);
      loss = loss * (static_cast<double>(n) / s.batch);
      loss.backward();
      value += loss.item<double>();
      if (s.micro_progress) s.micro_progress(from + n, s.batch);
    }
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    opt.step();
    if (!std::isfinite(value))
      throw std::runtime_error("training diverged (loss is not finite) at step " +
                               std::to_string(step));
    if (first.size() < 5) first.push_back(value);
    last.push_back(value);
    if (last.size() > 5) last.erase(last.begin());
    if (s.progress) {
      const double elapsed =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double per_step = elapsed / static_cast<double>(step - start + 1);
      s.progress({static_cast<int>(step / per_epoch) + 1, epochs, step + 1, total, value, lr,
                  per_step * static_cast<double>(total - step - 1)});
    }
    if ((step + 1) % per_epoch == 0 && step + 1 < total) save_checkpoint(step + 1);
  }
  auto mean = [](const std::vector<double>& v) {
    double sum = 0;
    for (double x : v) sum += x;
    return v.empty() ? 0.0 : sum / static_cast<double>(v.size());
  };
  result.loss_first = mean(first);
  result.loss_last = mean(last);
  result.steps = total;
  net->eval();
  ModelMetadata meta;
  meta.name = fs::path(s.out).parent_path().filename().string();
  meta.version = fs::path(s.out).filename().string();
  meta.objective = s.objective;
  meta.unroll_steps = *s.unroll_steps;
  meta.lk_surface_share = *s.lk_surface_share;
  if (s.objective == "lk" && *s.lk_surface_share > 0)
    meta.lk_surface_reference_m = *s.lk_surface_reference_m;
  if (use_lk) meta.lk_reach = *s.lk_reach;
  if (use_lk && *s.lk_robust_scale > 0) meta.lk_robust_scale = *s.lk_robust_scale;
  if (use_lk || use_anchor) {
    meta.view_noise_m = *s.view_noise_m;
    meta.view_occlusion_max = *s.view_occlusion_max;
  }
  meta.steps = total;
  meta.epochs = epochs;
  meta.loss_first = result.loss_first;
  meta.loss_last = result.loss_last;
  meta.data_summary = data.summary;
  meta.created = NowIso();
  model.Save(s.out, meta);
  fs::remove_all(checkpoint.dir);
  return result;
}

}  // namespace lprnet::model
