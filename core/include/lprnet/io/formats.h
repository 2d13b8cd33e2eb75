// Reading and writing point clouds by file extension: LAS, LAZ, PLY, PCD, XYZ/CSV text and
// GeoTIFF DSM rasters (read only).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/io/las.h"

namespace lprnet::io {

enum class Format { kLas, kLaz, kPly, kPcd, kXyz, kGeoTiff };

/// Format from the file extension (case-insensitive); throws IoError for unknown extensions.
Format FormatFromPath(const std::string& path);
/// LAS or LAZ: formats whose metadata (VLRs, scale, offset, point format) output can keep.
inline bool IsLasFamily(Format f) { return f == Format::kLas || f == Format::kLaz; }
/// Lower-case name used in CLI output: "las", "laz", "ply", "pcd", "xyz", "geotiff".
const char* FormatName(Format format);

/// What to keep while reading (applied chunk by chunk where the format allows streaming).
struct ReadOptions {
  std::size_t every = 1;                      ///< Keep every N-th point (1 = all).
  std::optional<std::array<double, 4>> crop;  ///< xmin, ymin, xmax, ymax in file coordinates.
  bool attributes = true;                     ///< false: coordinates only.
  /// Read as this format whatever the name says (a file opened by descriptor, /proc/self/fd/N).
  std::optional<Format> format;
};

/// Reads any supported file; las_metadata is filled for LAS input when non-null.
cloud::PointCloud ReadCloud(const std::string& path, const ReadOptions& options = {},
                            LasMetadata* las_metadata = nullptr);

/// How LAS / LAZ output quantises coordinates.
struct WriteOptions {
  /// Metres (CRS units) per integer step; unset: the source's scale, else millimetres.
  std::optional<std::array<double, 3>> scale;
};

/// Writes by extension, atomically. LAS / LAZ output given las_metadata keeps its VLRs, point
/// format, scale and offset, so records the pipeline did not change come out unchanged.
void WriteCloud(const std::string& path, const cloud::PointCloud& cloud,
                const LasMetadata* las_metadata = nullptr, const WriteOptions& options = {});

/// What `lprnet info` reports about a file.
struct CloudSummary {
  Format format = Format::kLas;
  uint64_t points = 0;
  cloud::Bounds bounds;  ///< Of the points themselves, not trusted from a header.
  cloud::Crs crs;
  std::vector<std::string> attributes;
  std::optional<LasMetadata> las;  ///< Header and records for LAS files.
};

/// Summarises a file; LAS is streamed (coordinates only), other formats are read whole.
CloudSummary SummarizeCloud(const std::string& path);

/// PLY, ASCII or binary (either endianness); vertex x/y/z plus known attributes.
cloud::PointCloud ReadPly(const std::string& path);
/// Binary little-endian PLY with float64 coordinates, so georeferenced data keeps precision.
void WritePly(const std::string& path, const cloud::PointCloud& cloud, bool ascii = false);

/// PCD through PCL; float32 or float64 x/y/z, optional intensity, rgb and label.
cloud::PointCloud ReadPcd(const std::string& path);
/// Binary PCD with float64 x/y/z (PCL reads it back without loss).
void WritePcd(const std::string& path, const cloud::PointCloud& cloud);

/// Whitespace-, comma- or semicolon-separated text; a header line may name the columns,
/// otherwise columns are x y z [intensity] | x y z r g b | x y z intensity r g b.
cloud::PointCloud ReadXyz(const std::string& path);
/// Text "x y z [intensity] [r g b]" with shortest round-trip decimal representation.
void WriteXyz(const std::string& path, const cloud::PointCloud& cloud);

/// Valid cell centres of band 1 of a raster (GDAL); nodata and non-finite cells are skipped.
/// Rasters above kMaxGeoTiffSide a side or kMaxGeoTiffCells cells, or whose blocks (tiles or
/// strips) decode to more than kMaxGeoTiffBlockBytes, are refused.
cloud::PointCloud ReadGeoTiff(const std::string& path);
inline constexpr int kMaxGeoTiffSide = 65536;
inline constexpr int64_t kMaxGeoTiffCells = 100'000'000;  // 10 000 x 10 000, 2.4 GB of points
inline constexpr int64_t kMaxGeoTiffBlockBytes = int64_t{512} << 20;  // one 10^8-cell float32 strip

}  // namespace lprnet::io
