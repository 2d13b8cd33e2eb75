// GeoTIFF (any GDAL raster) DSM: valid cell centres become points. Part of the lprnet-gdal
// module (common/modules.h).
#include <gdal_priv.h>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "../modules/gdal_impl.h"
#include "lprnet/io/crs.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

namespace lprnet::io {

cloud::PointCloud ReadGeoTiffFile(const std::string& path) {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALRegister_GTiff();
    CPLSetErrorHandler(CPLQuietErrorHandler);  // reasons are reported through IoError
  });
  std::unique_ptr<GDALDataset> ds(static_cast<GDALDataset*>(GDALOpen(path.c_str(), GA_ReadOnly)));
  if (!ds) {
    const std::string why = CPLGetLastErrorMsg();
    throw IoError("'" + path + "': not a readable GeoTIFF" + (why.empty() ? "" : " (" + why + ")"));
  }
  if (ds->GetRasterCount() < 1) throw IoError("'" + path + "': raster has no bands");
  const int w = ds->GetRasterXSize(), h = ds->GetRasterYSize();
  // A sparse TIFF declares any size in a few bytes; the points would follow the declared size.
  if (w > kMaxGeoTiffSide || h > kMaxGeoTiffSide ||
      static_cast<int64_t>(w) * h > kMaxGeoTiffCells) {
    throw IoError("'" + path + "': raster of " + std::to_string(w) + " x " + std::to_string(h) +
                  " cells is larger than lprnet reads (at most " + std::to_string(kMaxGeoTiffSide) +
                  " a side and " + std::to_string(kMaxGeoTiffCells) + " cells)");
  }
  GDALRasterBand* band = ds->GetRasterBand(1);
  // GDAL decodes a whole block (tile or strip, every band when pixel-interleaved) at once, and
  // a few header bytes can declare a block of gigabytes on a small raster.
  int bx = 0, by = 0;
  band->GetBlockSize(&bx, &by);
  const char* interleave = ds->GetMetadataItem("INTERLEAVE", "IMAGE_STRUCTURE");
  const int64_t samples =
      interleave && std::string(interleave) == "BAND" ? 1 : ds->GetRasterCount();
  const int64_t block_bytes = static_cast<int64_t>(std::max(bx, 0)) * std::max(by, 0) * samples *
                              GDALGetDataTypeSizeBytes(band->GetRasterDataType());
  if (block_bytes > kMaxGeoTiffBlockBytes) {
    throw IoError("'" + path + "': raster blocks of " + std::to_string(bx) + " x " +
                  std::to_string(by) + " cells x " + std::to_string(samples) +
                  " samples are larger than lprnet decodes (at most " +
                  std::to_string(kMaxGeoTiffBlockBytes >> 20) + " MiB a block)");
  }
  double gt[6];
  if (ds->GetGeoTransform(gt) != CE_None) {
    throw IoError("'" + path + "': raster has no geotransform, cell positions are unknown");
  }
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  cloud::PointCloud c;
  std::vector<double> row(static_cast<std::size_t>(w));
  for (int r = 0; r < h; ++r) {
    if (band->RasterIO(GF_Read, 0, r, w, 1, row.data(), w, 1, GDT_Float64, 0, 0) != CE_None) {
      throw IoError("'" + path + "': reading row " + std::to_string(r) + " failed");
    }
    for (int col = 0; col < w; ++col) {
      const double z = row[col];
      if (!std::isfinite(z) || (has_nodata && z == nodata)) continue;
      const double u = col + 0.5, v = r + 0.5;
      c.xyz.emplace_back(gt[0] + u * gt[1] + v * gt[2], gt[3] + u * gt[4] + v * gt[5], z);
    }
  }
  if (const char* wkt = ds->GetProjectionRef(); wkt && *wkt) {
    c.crs.wkt = wkt;
    ResolveCrs(c.crs);
  }
  return c;
}

}  // namespace lprnet::io

namespace lprnet::detail {

cloud::PointCloud ReadGeoTiffWithGdal(const std::string& path) { return io::ReadGeoTiffFile(path); }

}  // namespace lprnet::detail
