#include "lprnet/preprocess/unify.h"

#include <sstream>
#include <stdexcept>

#include "lprnet/io/crs.h"

namespace lprnet::preprocess {

UnitScale ToMetres(cloud::PointCloud& c) {
  UnitScale s{c.crs.linear_unit_m > 0 ? c.crs.linear_unit_m : 1.0,
              c.crs.vertical_unit_m > 0 ? c.crs.vertical_unit_m : 1.0};
  if (s.horizontal != 1.0 || s.vertical != 1.0) {
    for (auto& p : c.xyz) {
      p.x() *= s.horizontal;
      p.y() *= s.horizontal;
      p.z() *= s.vertical;
    }
  }
  c.crs.linear_unit_m = 1.0;
  c.crs.vertical_unit_m = 1.0;
  c.crs.linear_unit_name = "metre";
  return s;
}

void FromMetres(cloud::PointCloud& c, const UnitScale& units) {
  for (auto& p : c.xyz) {
    p.x() /= units.horizontal;
    p.y() /= units.horizontal;
    p.z() /= units.vertical;
  }
  c.crs.linear_unit_m = units.horizontal;
  c.crs.vertical_unit_m = units.vertical;
}

UnifyReport UnifyCrs(cloud::PointCloud& source, cloud::PointCloud& target,
                     const UnifySettings& settings) {
  if (!settings.source_crs.empty()) source.crs = io::CrsFromUserString(settings.source_crs);
  if (!settings.target_crs.empty()) target.crs = io::CrsFromUserString(settings.target_crs);
  UnifyReport report;
  const bool has_source = !source.crs.Empty(), has_target = !target.crs.Empty();
  if (has_source != has_target && !settings.force) {
    throw std::invalid_argument(std::string("the ") + (has_source ? "target" : "source") +
                                " cloud has no CRS while the other has one; give it one (e.g. --" +
                                (has_source ? "target" : "source") +
                                "-crs EPSG:n) or force registration without");
  }
  if (has_source && has_target) {
    if (!io::CrsEquivalent(source.crs, target.crs)) {
      io::Reproject(source, target.crs);
      report.reprojected = true;
    }
  } else if (has_target) {
    source.crs = target.crs;  // forced: the source is taken to be in the target's frame
  } else if (has_source) {
    target.crs = source.crs;  // forced: the target is taken to be in the source's frame
  }
  report.crs = target.crs.Describe();
  report.target_units = ToMetres(target);
  ToMetres(source);
  return report;
}

Eigen::Matrix4d TransformFromMetres(const Eigen::Matrix4d& t, const UnitScale& u) {
  const Eigen::Vector4d s(u.horizontal, u.horizontal, u.vertical, 1.0);
  return s.cwiseInverse().asDiagonal() * t * s.asDiagonal();
}

void CheckCoordinates(const cloud::PointCloud& c, const std::string& name,
                      const CoordinateLimits& limits) {
  cloud::Bounds box;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d& p = c.xyz[i];
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > limits.max_abs_m) {
      std::ostringstream why;
      why.precision(17);
      why << "the " << name << " cloud's point " << i << " (" << p.x() << ", " << p.y() << ", "
          << p.z() << ") is "
          << (p.allFinite() ? "beyond the coordinate limit of +-" : "not finite (limit +-")
          << limits.max_abs_m << " m" << (p.allFinite() ? "" : ")");
      throw std::invalid_argument(why.str());
    }
    box.Extend(p);
  }
  if (box.Empty()) return;
  const Eigen::Vector3d size = box.max - box.min;
  if (size.maxCoeff() > limits.max_extent_m) {
    std::ostringstream why;
    why << "the " << name << " cloud spans " << size.x() << " x " << size.y() << " x " << size.z()
        << " m; one cloud may span at most " << limits.max_extent_m << " m";
    throw std::invalid_argument(why.str());
  }
}

}  // namespace lprnet::preprocess
