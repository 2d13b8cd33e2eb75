// Cloth Simulation Filter (Zhang et al. 2016, "An Easy-to-Use Airborne LiDAR Data Filtering
// Method Based on Cloth Simulation"): ground / non-ground labels. Written here because no
// Debian package has it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::preprocess {

/// CSF parameters, in metres; the published defaults.
struct CsfSettings {
  double cloth_resolution = 0.5;  ///< Distance between neighbouring cloth particles.
  int rigidness = 3;              ///< 1 soft (rugged terrain) .. 3 hard (flat terrain).
  double time_step = 0.65;        ///< Gravity displacement per iteration is g * dt^2.
  double class_threshold = 0.5;   ///< Points closer than this to the cloth are ground.
  int iterations = 500;           ///< Upper bound; the simulation stops once the cloth settles.
  bool slope_smoothing = true;    ///< Post-process steep slopes (drop hanging particles).
  double height_threshold = 0.3;  ///< Slope smoothing: max step to a neighbouring settled particle.
  /// > 0: a cloth that would hold more particles is made coarser until it fits (survey blocks:
  /// the cost follows the cloth, and ground removal before ICP needs no 0.5 m cloth there).
  std::size_t max_particles = 0;
  /// > 0: max_particles coarsens the cloth at most to this spacing (m); a larger block then
  /// gets more particles, so its cost grows with its area instead of its cloth coarsening.
  double coarsest_resolution = 0;
};

/// Labels and a few facts about the run.
struct CsfResult {
  std::vector<uint8_t> ground;  ///< 1 = ground, one per point.
  std::size_t ground_count = 0;
  int iterations = 0;         ///< Iterations simulated before the cloth settled.
  std::size_t particles = 0;  ///< Cloth grid size; the cost grows with this, not with points.
  double resolution = 0;  ///< Cloth resolution used (m): the setting, or coarser (max_particles).
};

/// Runs CSF; coordinates are taken in the cloud's CRS units and converted to metres with
/// cloud.crs.linear_unit_m / vertical_unit_m, so the settings are always metres.
CsfResult ClothSimulationFilter(const cloud::PointCloud& cloud, const CsfSettings& settings = {});

/// Overall accuracy and Cohen's kappa of binary labels against a reference.
struct BinaryAgreement {
  double accuracy = 0;
  double kappa = 0;
  std::size_t true_positive = 0, false_positive = 0, true_negative = 0, false_negative = 0;
};
BinaryAgreement CompareLabels(const std::vector<uint8_t>& predicted,
                              const std::vector<uint8_t>& reference);

}  // namespace lprnet::preprocess
