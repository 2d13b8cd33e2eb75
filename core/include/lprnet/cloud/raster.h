// The max-z raster (highest point per cell) behind the DSM metrics and the coarse search, with
// its size checked before anything is allocated.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace lprnet::cloud {

/// Highest z per cell, NaN where a cell is empty; row-major, row 0 at y0.
struct MaxZGrid {
  double x0 = 0, y0 = 0, cell = 1;
  int width = 0, height = 0;
  std::vector<double> z;
};

/// Two cell indices packed into one hash key (j in the low 32 bits). Shifted as unsigned: a
/// negative index shifted left is undefined before C++20 (found by UBSan).
inline int64_t PackCell(int64_t i, int64_t j) {
  return static_cast<int64_t>((static_cast<uint64_t>(i) << 32) ^
                              (static_cast<uint64_t>(j) & 0xffffffffu));
}
/// The indices PackCell packed.
inline int64_t CellI(int64_t key) { return key >> 32; }
inline int64_t CellJ(int64_t key) { return static_cast<int32_t>(key & 0xffffffff); }

/// An empty frame from (x0, y0) reaching (x1, y1) at `cell`; throws std::invalid_argument when
/// a bound or the cell is not finite or positive, or the grid would exceed max_cells.
MaxZGrid GridFrame(double x0, double y0, double x1, double y1, double cell, double max_cells = 4e8);

/// Fills the frame's cells with the highest z of the points over them (others are skipped).
void RasterizeMaxZ(const std::vector<Eigen::Vector3d>& points, MaxZGrid* grid);

}  // namespace lprnet::cloud
