#include "lprnet/sim/pairs.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "lprnet/cloud/transform.h"
#include "lprnet/io/atomic_file.h"
#include "sim_util.h"

namespace lprnet::sim {

Eigen::Matrix4d RandomMisalignment(uint64_t seed, const Eigen::Vector3d& pivot,
                                   const Misalignment& range, double* rotation_deg,
                                   double* translation_m) {
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double angle = unit(rng) * range.max_rotation_deg;
  const double shift = unit(rng) * range.max_translation_m;
  const Eigen::Vector3d axis = detail::RandomUnitVector(rng);
  const Eigen::Vector3d direction = detail::RandomUnitVector(rng);
  if (rotation_deg) *rotation_deg = angle;
  if (translation_m) *translation_m = shift;
  return cloud::RigidAboutPivot(axis, angle * M_PI / 180.0, pivot, shift * direction);
}

Eigen::Matrix4d RandomScaling(uint64_t seed, const Eigen::Vector3d& pivot, double max_scale_ppm,
                              double* scale) {
  Eigen::Matrix4d scaling = Eigen::Matrix4d::Identity();
  double f = 1;
  if (max_scale_ppm > 0) {
    std::mt19937_64 rng(seed ^ 0x5ca1e5ca1eULL);
    f = 1 + std::uniform_real_distribution<double>(-1, 1)(rng) * max_scale_ppm * 1e-6;
    scaling.topLeftCorner<3, 3>() *= f;
    scaling.topRightCorner<3, 1>() = (1 - f) * pivot;
  }
  if (scale) *scale = f;
  return scaling;
}

namespace {

// Moves the source by a random misalignment pivoting on the tile's centroid; gt undoes it.
void Misalign(SimulatedPair& pair, cloud::PointCloud source, const cloud::PointCloud& tile,
              uint64_t seed, const Misalignment& range) {
  const Eigen::Vector3d c = cloud::Centroid(tile);
  Eigen::Matrix4d m = RandomMisalignment(seed, c, range, &pair.rotation_deg, &pair.translation_m);
  m = m * RandomScaling(seed, c, range.max_scale_ppm, &pair.scale);
  cloud::TransformInPlace(source, m);
  pair.source = std::move(source);
  pair.gt = m.inverse();
}

// Every protocol: the tile is the target; make(rng, pair) draws the source, which is then
// misaligned.
template <typename Make>
SimulatedPair Simulate(const cloud::PointCloud& tile, uint64_t seed, const Misalignment& range,
                       Make make) {
  if (tile.size() < 10)
    throw std::invalid_argument("simulation needs a tile with at least 10 points");
  std::mt19937_64 rng(seed);
  SimulatedPair pair;
  pair.target = tile;
  Misalign(pair, make(rng, pair), tile, seed, range);
  return pair;
}

}  // namespace

SimulatedPair SimulatePaper(const cloud::PointCloud& tile, uint64_t seed, const PaperProtocol& p) {
  return Simulate(tile, seed, p.misalignment, [&](std::mt19937_64& rng, SimulatedPair& pair) {
    cloud::PointCloud source = tile;
    std::normal_distribution<double> noise(0.0, p.noise_sigma_m);
    for (auto& q : source.xyz) q += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const double fraction =
        std::uniform_real_distribution<double>(p.min_occlusion, p.max_occlusion)(rng);
    pair.source_index.resize(tile.size());
    for (std::size_t i = 0; i < tile.size(); ++i) pair.source_index[i] = i;
    pair.occlusion = detail::OccludeDiscs(source, fraction, rng, &pair.source_index);
    return source;
  });
}

SimulatedPair SimulateHetero(const cloud::PointCloud& tile, uint64_t seed,
                             const HeteroProtocol& p) {
  return Simulate(tile, seed, p.misalignment, [&](std::mt19937_64& rng, SimulatedPair& pair) {
    return detail::PhotogrammetryLike(tile, p, rng, &pair.occlusion, &pair.source_index);
  });
}

SimulatedPair SimulateSurface(const cloud::PointCloud& tile, uint64_t seed,
                              const SurfaceProtocol& p) {
  return Simulate(tile, seed, p.misalignment, [&](std::mt19937_64& rng, SimulatedPair&) {
    return detail::SurfaceModel(tile, p, rng);
  });
}

const std::vector<std::string>& NegativeKinds() {
  static const std::vector<std::string> kinds = {"unrelated", "beyond-range", "flat", "roof",
                                                 "mirrored"};
  return kinds;
}

namespace {

// A plane z = sx x + sy y over a w x h rectangle at `density` points per m^2, with noise.
cloud::PointCloud Plane(double w, double h, double sx, double sy, double density, double sigma,
                        std::mt19937_64& rng) {
  std::uniform_real_distribution<double> ux(0, w), uy(0, h);
  std::normal_distribution<double> noise(0, sigma);
  cloud::PointCloud c;
  const auto n = static_cast<std::size_t>(w * h * density);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = ux(rng), y = uy(rng);
    c.xyz.emplace_back(x, y, sx * x + sy * y + noise(rng));
  }
  return c;
}

}  // namespace

SimulatedPair SimulateNegative(const std::string& kind, const cloud::PointCloud& tile,
                               const cloud::PointCloud& other, uint64_t seed) {
  if (tile.size() < 10 || other.size() < 10)
    throw std::invalid_argument("simulation needs tiles with at least 10 points");
  std::mt19937_64 rng(seed);
  cloud::PointCloud target = tile, source;
  if (kind == "unrelated") {
    // Another place, centred over this one: the footprints overlap, the content does not.
    source = other;
    const Eigen::Vector3d shift = cloud::Centroid(tile) - cloud::Centroid(other);
    for (auto& q : source.xyz) q += shift;
  } else if (kind == "beyond-range") {
    source = tile;
    const cloud::Bounds b = tile.ComputeBounds();
    const double extent = std::hypot(b.max.x() - b.min.x(), b.max.y() - b.min.y());
    const double a = std::uniform_real_distribution<double>(0, 2 * M_PI)(rng);
    const double d = std::uniform_real_distribution<double>(2.5, 4.0)(rng) * extent;
    for (auto& q : source.xyz) q += Eigen::Vector3d(d * std::cos(a), d * std::sin(a), 0);
    cloud::Crs utm;
    utm.epsg = 32633;  // any: both sides georeferenced in one CRS
    source.crs = target.crs = utm;
  } else if (kind == "flat" || kind == "roof") {
    const bool roof = kind == "roof";
    std::uniform_real_distribution<double> slope(-0.02, 0.02);
    const double sx = roof ? 0.58 : slope(rng), sy = roof ? 0.0 : slope(rng);
    const double w = roof ? 12 : 60, h = roof ? 8 : 60, density = roof ? 20 : 4;
    const Eigen::Vector3d at = cloud::Centroid(tile);
    target = Plane(w, h, sx, sy, density, 0.03, rng);
    source = Plane(w, h, sx, sy, density * 0.7, 0.03, rng);
    for (auto* c : {&target, &source})
      for (auto& q : c->xyz) q += at;
  } else if (kind == "mirrored") {
    source = tile;
    const double cx = cloud::Centroid(tile).x();
    for (auto& q : source.xyz) q.x() = 2 * cx - q.x();
  } else {
    throw std::invalid_argument("unknown negative kind '" + kind + "'");
  }
  if (kind != "flat" && kind != "roof") {
    std::normal_distribution<double> noise(0.0, 0.1);
    for (auto& q : source.xyz) q += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    detail::OccludeDiscs(source, std::uniform_real_distribution<double>(0.2, 0.5)(rng), rng);
  }
  SimulatedPair pair;
  pair.target = std::move(target);
  Misalign(pair, std::move(source), pair.target, seed, Misalignment{});
  pair.gt = Eigen::Matrix4d::Identity();
  return pair;
}

void WriteTransform(const std::string& path, const Eigen::Matrix4d& t) {
  std::ostringstream out;
  out.precision(17);
  for (int r = 0; r < 4; ++r)
    out << t(r, 0) << ' ' << t(r, 1) << ' ' << t(r, 2) << ' ' << t(r, 3) << '\n';
  io::WriteFileAtomically(path, out.str());
}

Eigen::Matrix4d ReadTransform(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open transform '" + path + "'");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (char& ch : text) {
    if (ch == ',' || ch == '[' || ch == ']' || ch == ';') ch = ' ';
  }
  std::istringstream s(text);
  Eigen::Matrix4d t;
  for (int k = 0; k < 16; ++k) {
    if (!(s >> t(k / 4, k % 4)) || !std::isfinite(t(k / 4, k % 4))) {
      throw std::runtime_error("'" + path + "': a transform needs 16 finite numbers (4 rows of 4)");
    }
  }
  std::string rest;
  if (s >> rest) throw std::runtime_error("'" + path + "': more than 16 numbers");
  // A similarity too (one uniform scale: what --scale-ppm truths and similarity results are).
  const double det = t.topLeftCorner<3, 3>().determinant();
  const Eigen::Matrix3d r = t.topLeftCorner<3, 3>() / std::cbrt(det);
  if (!(det > 0) || (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
      (t.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9) {
    throw std::runtime_error("'" + path +
                             "': not a rigid or similarity transform (rotation, one uniform "
                             "scale, translation)");
  }
  return t;
}

}  // namespace lprnet::sim
