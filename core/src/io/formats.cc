#include "lprnet/io/formats.h"

#include <algorithm>
#include <filesystem>

#include "../common/modules.h"
#include "lprnet/io/error.h"

namespace lprnet::io {
namespace {

std::string Extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext;
}

// Applies --every / --crop to one chunk; `seen` counts points before this chunk so thinning is
// the same whether a file is read in one piece or in chunks.
void Thin(cloud::PointCloud& c, const ReadOptions& o, uint64_t seen) {
  if (o.every <= 1 && !o.crop) return;
  std::vector<bool> keep(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    bool k = o.every <= 1 || (seen + i) % o.every == 0;
    if (k && o.crop) {
      const auto& r = *o.crop;
      const auto& p = c.xyz[i];
      k = p.x() >= r[0] && p.y() >= r[1] && p.x() <= r[2] && p.y() <= r[3];
    }
    keep[i] = k;
  }
  c.Filter(keep);
}

}  // namespace

Format FormatFromPath(const std::string& path) {
  const std::string ext = Extension(path);
  if (ext == ".las") return Format::kLas;
  if (ext == ".laz") return Format::kLaz;
  if (ext == ".ply") return Format::kPly;
  if (ext == ".pcd") return Format::kPcd;
  if (ext == ".xyz" || ext == ".txt" || ext == ".csv" || ext == ".pts") return Format::kXyz;
  if (ext == ".tif" || ext == ".tiff") return Format::kGeoTiff;
  throw IoError("'" + path + "': unsupported file extension '" + ext +
                "' (supported: .las .ply .pcd .xyz .txt .csv .pts .tif .tiff)");
}

const char* FormatName(Format format) {
  switch (format) {
    case Format::kLas:
      return "las";
    case Format::kLaz:
      return "laz";
    case Format::kPly:
      return "ply";
    case Format::kPcd:
      return "pcd";
    case Format::kXyz:
      return "xyz";
    case Format::kGeoTiff:
      return "geotiff";
  }
  return "unknown";
}

cloud::PointCloud ReadCloud(const std::string& path, const ReadOptions& options,
                            LasMetadata* las_metadata) {
  const Format format = options.format ? *options.format : FormatFromPath(path);
  if (options.crop) {
    const auto& r = *options.crop;
    if (!(r[0] <= r[2] && r[1] <= r[3])) {
      throw IoError("crop rectangle must be xmin,ymin,xmax,ymax with min <= max");
    }
  }
  cloud::PointCloud c;
  switch (format) {
    case Format::kLaz:  // the reader tells LAS from LAZ by the header, whatever the name
    case Format::kLas: {
      LasReadOptions lo;
      lo.attributes = options.attributes;
      if (options.every <= 1 && !options.crop) return ReadLas(path, las_metadata, lo);
      LasReader reader(path, lo);
      if (las_metadata) *las_metadata = reader.metadata();
      cloud::PointCloud chunk;
      uint64_t seen = 0;
      while (std::size_t n = reader.ReadChunk(chunk, lo.chunk_points)) {
        Thin(chunk, options, seen);
        seen += n;
        c.Append(chunk);
      }
      c.crs = reader.crs();
      return c;
    }
    case Format::kPly:
      c = ReadPly(path);
      break;
    case Format::kPcd:
      c = ReadPcd(path);
      break;
    case Format::kXyz:
      c = ReadXyz(path);
      break;
    case Format::kGeoTiff:
      c = ReadGeoTiff(path);
      break;
  }
  Thin(c, options, 0);
  return c;
}

CloudSummary SummarizeCloud(const std::string& path) {
  CloudSummary s;
  s.format = FormatFromPath(path);
  if (s.format != Format::kLas && s.format != Format::kLaz) {
    cloud::PointCloud c = ReadCloud(path);
    s.points = c.size();
    s.bounds = c.ComputeBounds();
    s.crs = c.crs;
    s.attributes = c.AttributeNames();
    return s;
  }
  LasReadOptions lo;
  lo.attributes = false;
  LasReader reader(path, lo);
  s.format = reader.compressed() ? Format::kLaz : Format::kLas;
  s.las = reader.metadata();
  s.crs = reader.crs();
  cloud::PointCloud chunk;
  while (std::size_t n = reader.ReadChunk(chunk, lo.chunk_points)) {
    s.points += n;
    for (const auto& p : chunk.xyz) s.bounds.Extend(p);
  }
  // The attribute set of a LAS file follows from its point format alone.
  s.attributes = cloud::AttributeNames(reader.attributes());
  return s;
}

void WriteCloud(const std::string& path, const cloud::PointCloud& cloud,
                const LasMetadata* las_metadata, const WriteOptions& options) {
  const Format format = FormatFromPath(path);
  switch (format) {
    case Format::kLas:
    case Format::kLaz: {
      LasWriteOptions o;
      o.compress = format == Format::kLaz;
      if (las_metadata) {
        const LasHeader& hd = las_metadata->header;
        o.vlrs = las_metadata->vlrs;
        o.file_source_id = hd.file_source_id;
        o.global_encoding = hd.global_encoding;
        // Keep the source's point format when it still carries every attribute.
        const int pf = hd.point_format;
        o.point_format = LasFormatCanStore(pf, cloud) ? pf : LasChoosePointFormat(cloud);
        o.version_minor = std::max<int>(hd.version_minor, LasMinVersionMinor(o.point_format));
        // The source's scale and offset keep unchanged records unchanged; points moved out of
        // the offset's 32-bit reach get an offset at their centre.
        o.scale = hd.scale;
        o.offset = hd.offset;
        o.auto_offset = !LasFits(cloud, o.scale, o.offset);
      }
      if (options.scale) {
        o.scale = *options.scale;
        o.auto_offset = !las_metadata || !LasFits(cloud, o.scale, o.offset);
      }
      WriteLas(path, cloud, o);
      return;
    }
    case Format::kPly:
      WritePly(path, cloud);
      return;
    case Format::kPcd:
      WritePcd(path, cloud);
      return;
    case Format::kXyz:
      WriteXyz(path, cloud);
      return;
    case Format::kGeoTiff:
      throw IoError("'" + path +
                    "': GeoTIFF is an input format only; write .las, .ply, .pcd or .xyz");
  }
}

// PCL and GDAL live in modules loaded on first use (common/modules.h).
void WritePcd(const std::string& path, const cloud::PointCloud& cloud) {
  detail::Pcl().write_pcd(path, cloud);
}
cloud::PointCloud ReadGeoTiff(const std::string& path) { return detail::Gdal().read_geotiff(path); }

}  // namespace lprnet::io
