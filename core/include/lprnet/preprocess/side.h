// One side of a registration given as several files (a national LiDAR's 1 km tiles, a drone
// block's flights) or folders of them, read as one cloud (issue 13).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/io/las.h"

namespace lprnet::preprocess {

/// Which part of a side to read.
struct SideOptions {
  /// xmin, ymin, xmax, ymax in `window_crs`: files in that CRS are cropped to it while read,
  /// and LAS / LAZ files whose header bounds miss it are not read at all. Files in another CRS
  /// are read whole (their footprint is not comparable without reprojection).
  std::optional<std::array<double, 4>> window;
  cloud::Crs window_crs;
};

/// What was read.
struct SideRead {
  cloud::PointCloud cloud;             ///< In the first file's CRS and units.
  std::vector<std::string> files;      ///< Read, in order.
  std::vector<std::string> skipped;    ///< LAS files outside the window, by header bounds.
  std::optional<io::LasMetadata> las;  ///< The first LAS file's metadata (for LAS output).
};

/// Folders replaced by the point-cloud files inside them (.las .laz .ply .pcd .xyz, sorted by
/// name);
/// throws std::invalid_argument for a folder without any or an empty list.
std::vector<std::string> ExpandCloudPaths(const std::vector<std::string>& paths);

/// Reads the files (folders expanded) as one cloud: files in another CRS than the first are
/// reprojected into it; throws std::invalid_argument when nothing lies in the window, or
/// when one file has a CRS and another none.
SideRead ReadSide(const std::vector<std::string>& paths, const SideOptions& options = {});

/// Appends `part` (read from `name`) to a side's cloud, reprojecting it into the side's CRS and
/// units first when they differ; throws std::invalid_argument when one has a CRS and the other
/// none. An empty side takes the part as it is.
void AppendToSide(cloud::PointCloud& side, cloud::PointCloud part, const std::string& name);

/// The box a side's counterpart is read within: `c`'s bounds grown by `margin_m` metres (at
/// least) or half its larger extent, in `c`'s coordinates.
std::array<double, 4> ReadWindow(const cloud::PointCloud& c, double margin_m = 100);

/// Both sides of a registration: the source read whole, the target, when it is several files,
/// only near the source (ReadWindow) unless `crs_overridden` (a CRS given by the user changes
/// what the files' coordinates mean). One target file is read whole.
struct PairRead {
  SideRead source, target;
};
PairRead ReadPair(const std::vector<std::string>& source, const std::vector<std::string>& target,
                  bool crs_overridden = false);

}  // namespace lprnet::preprocess
