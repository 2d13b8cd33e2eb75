#include "lprnet/sim/scene.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <random>

#include "lprnet/cloud/transform.h"
#include "sim_util.h"

namespace lprnet::sim {
namespace {

struct Building {
  Eigen::Vector2d centre;
  double half_a, half_b, heading;  // footprint half sizes along its own axes, and its yaw
  double base, height, ridge;      // ridge = extra height of a gable roof (0 = flat)
};

struct Tree {
  Eigen::Vector2d centre;
  double radius, top, depth;  // crown radius, crown top above ground, crown depth
};

enum Surface : uint8_t { kGround = 2, kVegetation = 5, kBuilding = 6 };

class World {
 public:
  World(const SceneSettings& s, std::mt19937_64& rng) : s_(s) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < 3; ++k) {
      waves_.push_back(
          {0.3 + 1.2 * u(rng), 40 + 110 * u(rng), 2 * M_PI * u(rng), 2 * M_PI * u(rng)});
    }
    for (int tries = 0; static_cast<int>(buildings_.size()) < s.buildings && tries < 500; ++tries) {
      Building b{{s.size_m * (0.1 + 0.8 * u(rng)), s.size_m * (0.1 + 0.8 * u(rng))},
                 4 + 6 * u(rng),
                 4 + 6 * u(rng),
                 M_PI * u(rng),
                 0,
                 4 + 11 * u(rng),
                 u(rng) < 0.5 ? 0.0 : 2 + 2 * u(rng)};
      bool clear = true;
      for (const auto& o : buildings_) {
        clear &= (o.centre - b.centre).norm() >
                 std::hypot(o.half_a, o.half_b) + std::hypot(b.half_a, b.half_b) + 3;
      }
      if (!clear) continue;
      b.base = Terrain(b.centre.x(), b.centre.y());
      buildings_.push_back(b);
    }
    for (int tries = 0; static_cast<int>(trees_.size()) < s.trees && tries < 2000; ++tries) {
      Tree t{{s.size_m * u(rng), s.size_m * u(rng)}, 2 + 2.5 * u(rng), 6 + 10 * u(rng), 0};
      t.depth = 0.6 * t.top;
      bool clear = true;
      for (const auto& b : buildings_) {
        clear &= (b.centre - t.centre).norm() > std::hypot(b.half_a, b.half_b) + t.radius + 1;
      }
      if (clear) trees_.push_back(t);
    }
  }

  double Terrain(double x, double y) const {
    double z = 100.0 + 0.01 * x;
    for (const auto& w : waves_) {
      z += w.amplitude *
           std::sin(2 * M_PI * (x * std::cos(w.heading) + y * std::sin(w.heading)) / w.length +
                    w.phase);
    }
    return z;
  }

  // Height and kind of the top surface at (x, y); crown_ground returns the ground under a crown.
  double Top(double x, double y, Surface* kind, double* ground) const {
    const double g = Terrain(x, y);
    *ground = g;
    double best = g;
    *kind = kGround;
    for (const auto& b : buildings_) {
      const Eigen::Vector2d d(x - b.centre.x(), y - b.centre.y());
      const double a = d.x() * std::cos(b.heading) + d.y() * std::sin(b.heading);
      const double c = -d.x() * std::sin(b.heading) + d.y() * std::cos(b.heading);
      if (std::abs(a) > b.half_a || std::abs(c) > b.half_b) continue;
      const double roof = b.base + b.height + b.ridge * (1.0 - std::abs(c) / b.half_b);
      if (roof > best) {
        best = roof;
        *kind = kBuilding;
      }
    }
    for (const auto& t : trees_) {
      const double r = (Eigen::Vector2d(x, y) - t.centre).norm();
      if (r >= t.radius) continue;
      const double crown =
          g + t.top - t.depth + t.depth * std::sqrt(1.0 - (r / t.radius) * (r / t.radius));
      if (crown > best) {
        best = crown;
        *kind = kVegetation;
      }
    }
    return best;
  }

 private:
  struct Wave {
    double amplitude, length, heading, phase;
  };
  const SceneSettings& s_;
  std::vector<Wave> waves_;
  std::vector<Building> buildings_;
  std::vector<Tree> trees_;
};

}  // namespace

Eigen::Vector3d Deform(const Eigen::Vector3d& p, const SceneSettings& s) {
  const double half = 0.5 * s.size_m;
  const Eigen::Vector2d c(s.origin_x + half, s.origin_y + half);
  const Eigen::Vector2d d = p.head<2>() - c;
  const double z = p.z() + s.doming_m * d.squaredNorm() / (2 * half * half);
  const double angle = s.drift_deg_per_km * (d.x() / 1000.0) * M_PI / 180.0;
  const Eigen::Vector2d turned = Eigen::Rotation2Dd(angle) * d + c;
  return {turned.x(), turned.y(), z};
}

Scene MakeScene(const SceneSettings& s) {
  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.02);
  const World world(s, rng);
  Scene scene;

  // LiDAR: one pulse per sample; a pulse into a crown returns from foliage and sometimes again
  // from the ground beneath it.
  const std::size_t pulses = s.lidar_points > 0
                                 ? s.lidar_points
                                 : static_cast<std::size_t>(s.lidar_density * s.size_m * s.size_m);
  cloud::PointCloud& lidar = scene.lidar;
  lidar.xyz.reserve(pulses + pulses / 4);
  double gps = 1.0e5;
  auto emit = [&](double x, double y, double z, uint8_t cls, uint8_t ret, uint8_t nret) {
    lidar.xyz.emplace_back(s.origin_x + x, s.origin_y + y, z + noise(rng));
    lidar.classification.push_back(cls);
    lidar.return_number.push_back(ret);
    lidar.number_of_returns.push_back(nret);
    lidar.intensity.push_back(static_cast<uint16_t>((cls == kBuilding     ? 900
                                                     : cls == kVegetation ? 400
                                                                          : 250) *
                                                    (0.8 + 0.4 * u(rng))));
    lidar.gps_time.push_back(gps);
  };
  for (std::size_t i = 0; i < pulses; ++i) {
    const double x = u(rng) * s.size_m, y = u(rng) * s.size_m;
    Surface kind;
    double ground;
    const double top = world.Top(x, y, &kind, &ground);
    gps += 1e-5;
    if (kind == kVegetation) {
      const double leaf = top - 0.25 * u(rng) * (top - ground);
      const bool through = u(rng) < s.canopy_penetration;
      emit(x, y, leaf, kVegetation, 1, through ? 2 : 1);
      if (through) emit(x, y, ground, kGround, 2, 2);
    } else {
      emit(x, y, top, kind, 1, 1);
    }
  }
  lidar.crs.epsg = s.epsg;

  if (s.make_photo) {
    // The camera sees the top surface only; photogrammetric effects come from the shared model.
    cloud::PointCloud surface;
    const auto samples = static_cast<std::size_t>(s.photo_density * s.size_m * s.size_m);
    surface.xyz.reserve(samples);
    surface.rgb.reserve(samples);
    for (std::size_t i = 0; i < samples; ++i) {
      const double x = u(rng) * s.size_m, y = u(rng) * s.size_m;
      Surface kind;
      double ground;
      const double z = world.Top(x, y, &kind, &ground);
      surface.xyz.emplace_back(s.origin_x + x, s.origin_y + y, z);
      const double shade = 0.8 + 0.4 * u(rng);
      const std::array<double, 3> base = kind == kBuilding ? std::array<double, 3>{170, 80, 60}
                                         : kind == kVegetation
                                             ? std::array<double, 3>{60, 130, 50}
                                             : std::array<double, 3>{140, 130, 110};
      surface.rgb.push_back({static_cast<uint16_t>(std::min(255.0, base[0] * shade) * 257),
                             static_cast<uint16_t>(std::min(255.0, base[1] * shade) * 257),
                             static_cast<uint16_t>(std::min(255.0, base[2] * shade) * 257)});
    }
    HeteroProtocol photo_model;
    photo_model.top_band_m = 0.3;
    scene.photo = detail::PhotogrammetryLike(surface, photo_model, rng, nullptr);
    scene.photo.crs.epsg = s.epsg;
    if (s.doming_m != 0 || s.drift_deg_per_km != 0)
      for (auto& p : scene.photo.xyz) p = Deform(p, s);
    const Eigen::Vector3d c = cloud::Centroid(lidar);
    const Eigen::Matrix4d m = RandomMisalignment(s.seed, c, s.misalignment) *
                              RandomScaling(s.seed, c, s.misalignment.max_scale_ppm);
    cloud::TransformInPlace(scene.photo, m);
    scene.gt = m.inverse();
  }
  return scene;
}

}  // namespace lprnet::sim
