// The max-z raster (highest point per cell) behind the DSM metrics and the coarse search, with
// its size checked before anything is allocated.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace lprnet::cloud {

/// Highest z per cell, NaN where a cell is empty; row-major, row 0 at y0.
struct MaxZGrid {
  double x0 = 0, y0 = 0, cell = 1;
  int width = 0, height = 0;
  std::vector<double> z;
};

/// An empty frame from (x0, y0) reaching (x1, y1) at `cell`; throws std::invalid_argument when
/// a bound or the cell is not finite or positive, or the grid would exceed max_cells.
MaxZGrid GridFrame(double x0, double y0, double x1, double y1, double cell, double max_cells = 4e8);

/// Fills the frame's cells with the highest z of the points over them (others are skipped).
void RasterizeMaxZ(const std::vector<Eigen::Vector3d>& points, MaxZGrid* grid);

}  // namespace lprnet::cloud
