#include "lprnet/cloud/raster.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace lprnet::cloud {

MaxZGrid GridFrame(double x0, double y0, double x1, double y1, double cell, double max_cells) {
  if (!(cell > 0) || !std::isfinite(cell))
    throw std::invalid_argument("raster cell size must be positive and finite");
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1))
    throw std::invalid_argument("raster bounds are not finite");
  // Sides in double first: an int conversion of a huge side is undefined.
  const double w = std::floor((x1 - x0) / cell) + 1, h = std::floor((y1 - y0) / cell) + 1;
  if (!(w >= 1 && h >= 1) || w * h > max_cells) {
    throw std::invalid_argument("a " + std::to_string(x1 - x0) + " x " + std::to_string(y1 - y0) +
                                " m extent at " + std::to_string(cell) +
                                " m cells is too large a raster");
  }
  MaxZGrid g;
  g.x0 = x0;
  g.y0 = y0;
  g.cell = cell;
  g.width = static_cast<int>(w);
  g.height = static_cast<int>(h);
  return g;
}

void RasterizeMaxZ(const std::vector<Eigen::Vector3d>& points, MaxZGrid* g) {
  g->z.assign(static_cast<std::size_t>(g->width) * static_cast<std::size_t>(g->height),
              std::nan(""));
  for (const auto& p : points) {
    const double fi = std::floor((p.x() - g->x0) / g->cell);
    const double fj = std::floor((p.y() - g->y0) / g->cell);
    if (!(fi >= 0 && fj >= 0 && fi < g->width && fj < g->height)) continue;
    double& z = g->z[static_cast<std::size_t>(fj) * static_cast<std::size_t>(g->width) +
                     static_cast<std::size_t>(fi)];
    if (!(z >= p.z())) z = p.z();
  }
}

}  // namespace lprnet::cloud
