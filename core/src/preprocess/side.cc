#include "lprnet/preprocess/side.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <stdexcept>

#include "lprnet/io/crs.h"
#include "lprnet/io/formats.h"
#include "lprnet/preprocess/unify.h"

namespace lprnet::preprocess {
namespace {

namespace fs = std::filesystem;

// Folders hold many kinds of files: only unambiguous point-cloud extensions are taken (text
// and raster clouds, .txt / .csv / .tif, must be named one by one).
bool KnownFormat(const fs::path& p) {
  std::string ext = p.extension().string();
  for (auto& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext == ".las" || ext == ".laz" || ext == ".ply" || ext == ".pcd" || ext == ".xyz";
}

bool Misses(const io::LasHeader& h, const std::array<double, 4>& w) {
  return h.max[0] < w[0] || h.min[0] > w[2] || h.max[1] < w[1] || h.min[1] > w[3];
}

bool SameCrs(const cloud::Crs& a, const cloud::Crs& b) {
  return (a.Empty() && b.Empty()) || (!a.Empty() && !b.Empty() && io::CrsEquivalent(a, b));
}

}  // namespace

std::vector<std::string> ExpandCloudPaths(const std::vector<std::string>& paths) {
  std::vector<std::string> out;
  for (const auto& p : paths) {
    std::error_code ec;
    if (!fs::is_directory(p, ec)) {
      out.push_back(p);
      continue;
    }
    std::vector<std::string> inside;
    for (const auto& e : fs::directory_iterator(p)) {
      if (e.is_regular_file() && KnownFormat(e.path())) inside.push_back(e.path().string());
    }
    if (inside.empty())
      throw std::invalid_argument("folder '" + p + "' holds no point-cloud files");
    std::sort(inside.begin(), inside.end());
    out.insert(out.end(), inside.begin(), inside.end());
  }
  if (out.empty()) throw std::invalid_argument("no point-cloud files given");
  return out;
}

SideRead ReadSide(const std::vector<std::string>& paths, const SideOptions& o) {
  SideRead out;
  const std::vector<std::string> files = ExpandCloudPaths(paths);
  bool first = true;
  for (const auto& f : files) {
    const io::Format format = io::FormatFromPath(f);
    io::ReadOptions ro;
    bool filter = false;  // formats without a header of bounds: cropped once read
    if (o.window) {
      if (io::IsLasFamily(format)) {
        // The header's bounds and CRS decide before any point is decoded.
        io::LasReadOptions header_only;
        header_only.attributes = false;
        const io::LasReader reader(f, header_only);
        if (SameCrs(reader.crs(), o.window_crs)) {
          if (Misses(reader.metadata().header, *o.window)) {
            out.skipped.push_back(f);
            continue;
          }
          ro.crop = *o.window;
        }
      } else {
        filter = true;
      }
    }
    io::LasMetadata meta;
    cloud::PointCloud part = io::ReadCloud(f, ro, io::IsLasFamily(format) ? &meta : nullptr);
    if (filter && SameCrs(part.crs, o.window_crs)) {
      const auto& w = *o.window;
      std::vector<bool> keep(part.size());
      for (std::size_t i = 0; i < part.size(); ++i) {
        const auto& p = part.xyz[i];
        keep[i] = p.x() >= w[0] && p.x() <= w[2] && p.y() >= w[1] && p.y() <= w[3];
      }
      part.Filter(keep);
    }
    if (part.size() == 0) {
      out.skipped.push_back(f);
      continue;
    }
    if (first) {
      out.cloud = std::move(part);
      if (io::IsLasFamily(format)) out.las = meta;
      first = false;
    } else {
      AppendToSide(out.cloud, std::move(part), f);
    }
    out.files.push_back(f);
  }
  if (first) {
    throw std::invalid_argument("none of the " + std::to_string(files.size()) +
                                " files overlaps the other side's footprint");
  }
  return out;
}

void AppendToSide(cloud::PointCloud& side, cloud::PointCloud part, const std::string& name) {
  if (side.empty()) {
    side = std::move(part);
    return;
  }
  if (!SameCrs(part.crs, side.crs)) {
    if (part.crs.Empty() || side.crs.Empty()) {
      throw std::invalid_argument("the files of one side disagree on the CRS: '" + name + "' has " +
                                  (part.crs.Empty() ? "none" : part.crs.Describe()) +
                                  ", the first file " +
                                  (side.crs.Empty() ? "none" : side.crs.Describe()));
    }
    // Into the side's CRS and units (UnifyCrs works in metres).
    cloud::PointCloud anchor;
    anchor.crs = side.crs;
    anchor.xyz.push_back(side.xyz.front());
    const UnifyReport u = UnifyCrs(part, anchor);
    FromMetres(part, u.target_units);
    part.crs = side.crs;
  }
  side.Append(part);
}

std::array<double, 4> ReadWindow(const cloud::PointCloud& c, double margin_m) {
  const cloud::Bounds b = c.ComputeBounds();
  const double unit = c.crs.linear_unit_m > 0 ? c.crs.linear_unit_m : 1.0;
  const double extent = std::max(b.max.x() - b.min.x(), b.max.y() - b.min.y());
  const double grow = std::max(margin_m / unit, 0.5 * extent);
  return {b.min.x() - grow, b.min.y() - grow, b.max.x() + grow, b.max.y() + grow};
}

PairRead ReadPair(const std::vector<std::string>& source, const std::vector<std::string>& target,
                  bool crs_overridden) {
  PairRead out;
  out.source = ReadSide(source);
  SideOptions near;
  const std::vector<std::string> target_files = ExpandCloudPaths(target);
  if (target_files.size() > 1 && !crs_overridden) {
    near.window = ReadWindow(out.source.cloud);
    near.window_crs = out.source.cloud.crs;
  }
  out.target = ReadSide(target_files, near);
  return out;
}

}  // namespace lprnet::preprocess
