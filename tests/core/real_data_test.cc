// Every file in tests/data is read; counts come from its README, bounds from an
// independent reading of each file (header bytes, or the text itself).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "test_util.h"

namespace lprnet::io {
namespace {

struct Expected {
  const char* file;
  uint64_t points;  // from tests/data/README.md
};

void PrintTo(const Expected& e, std::ostream* os) { *os << e.file; }

// Minimal, separate header parser: only what the test compares against.
struct RawHeader {
  uint64_t count = 0;
  double scale[3], min[3], max[3];
};

RawHeader ParseHeader(const std::string& path) {
  const std::vector<uint8_t> b = testing::ReadBytes(path);
  RawHeader h{};
  EXPECT_GE(b.size(), 227u);
  if (b.size() < 227) return h;
  uint32_t legacy;
  std::memcpy(&legacy, &b[107], 4);
  h.count = legacy;
  if (b[25] >= 4 && b.size() >= 375) {
    uint64_t c64;
    std::memcpy(&c64, &b[247], 8);
    if (c64) h.count = c64;
  }
  for (int k = 0; k < 3; ++k) {
    std::memcpy(&h.scale[k], &b[131 + 8 * k], 8);
    std::memcpy(&h.max[k], &b[179 + 16 * k], 8);
    std::memcpy(&h.min[k], &b[187 + 16 * k], 8);
  }
  return h;
}

class RealLas : public ::testing::TestWithParam<Expected> {};

TEST_P(RealLas, CountAndBoundsMatchReadmeAndHeader) {
  const Expected e = GetParam();
  const std::string path = testing::DataFile(e.file);
  const RawHeader h = ParseHeader(path);
  const cloud::PointCloud c = ReadCloud(path);
  EXPECT_EQ(c.size(), e.points);
  EXPECT_EQ(h.count, e.points);
  const cloud::Bounds b = c.ComputeBounds();
  for (int k = 0; k < 3; ++k) {
    // Headers may store bounds unquantised (brighton_small): allow one scale step.
    EXPECT_NEAR(b.min[k], h.min[k], h.scale[k] + 1e-9) << e.file << " axis " << k;
    EXPECT_NEAR(b.max[k], h.max[k], h.scale[k] + 1e-9) << e.file << " axis " << k;
  }
  c.CheckConsistent();
  const CloudSummary s = SummarizeCloud(path);
  EXPECT_EQ(s.points, e.points);
  EXPECT_EQ(s.bounds.min, b.min);
  EXPECT_EQ(s.bounds.max, b.max);
}

INSTANTIATE_TEST_SUITE_P(SharedData, RealLas,
                         ::testing::Values(Expected{"lidar/autzen_trim.las", 110000},
                                           Expected{"lidar/autzen-bmx-2010.las", 829},
                                           Expected{"lidar/autzen-bmx-2023.las", 687},
                                           Expected{"lidar/warsaw_small.las", 3000},
                                           Expected{"lidar/Haus29_ID04_FWF_V13_amp.las", 155528},
                                           Expected{"cross_source/pc.las", 222224}),
                         [](const auto& param_info) {
                           std::string name =
                               std::filesystem::path(param_info.param.file).stem().string();
                           for (char& ch : name) {
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           }
                           return name;
                         });

// Bounds of "x y z ..." text lines, skipping anything that does not start with a number.
cloud::Bounds TextBounds(const std::string& path, std::size_t* count, bool after_data_line) {
  std::ifstream in(path);
  std::string line;
  cloud::Bounds b;
  bool data = !after_data_line;
  *count = 0;
  while (std::getline(in, line)) {
    if (!data) {
      data = line.rfind("DATA", 0) == 0;
      continue;
    }
    std::istringstream ls(line);
    Eigen::Vector3d p;
    if (ls >> p.x() >> p.y() >> p.z()) {
      b.Extend(p);
      ++*count;
    }
  }
  return b;
}

void ExpectBoundsNear(const cloud::Bounds& a, const cloud::Bounds& b, double tol) {
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(a.min[k], b.min[k], tol);
    EXPECT_NEAR(a.max[k], b.max[k], tol);
  }
}

TEST(RealData, BunnyPcdAndXyz) {
  for (auto [file, expected, pcd] :
       {std::tuple{"bunny/bun0.pcd", 397, true}, std::tuple{"bunny/bun4.pcd", 361, true},
        std::tuple{"bunny/bunny_part1.xyz", 20702, false},
        std::tuple{"bunny/bunny_part2.xyz", 21637, false}}) {
    const std::string path = testing::DataFile(file);
    const cloud::PointCloud c = ReadCloud(path);
    EXPECT_EQ(c.size(), static_cast<std::size_t>(expected)) << file;
    std::size_t text_count = 0;
    const cloud::Bounds independent = TextBounds(path, &text_count, pcd);
    EXPECT_EQ(text_count, c.size()) << file;
    ExpectBoundsNear(c.ComputeBounds(), independent, pcd ? 1e-6 : 1e-9);
  }
}

TEST(RealData, DsmRasterMatchesItsCellList) {
  const std::string tif = testing::DataFile("cross_source/AOI-DigitalSurfaceModel.tif");
  // Every 7th line of the authors' own list of valid cell centres (tests/data/README.md).
  const std::string cells =
      testing::DataFile("cross_source/AOI-DigitalSurfaceModel_cells_every7.xyz");
  const cloud::PointCloud dsm = ReadCloud(tif);
  EXPECT_EQ(dsm.size(), 134628u);  // valid cells of a 463 x 432 raster; nodata skipped
  EXPECT_EQ(dsm.crs.epsg, 32616);
  const cloud::PointCloud listed = ReadCloud(cells);
  std::size_t n = 0;
  TextBounds(cells, &n, false);
  ASSERT_EQ(listed.size(), n);
  ASSERT_EQ(n, 19233u);
  // Each listed cell is a point of the raster, height included (cells are 1 m apart, so the
  // nearest raster point within 1 cm is that cell).
  std::map<std::pair<long, long>, double> by_cell;
  for (const auto& p : dsm.xyz) by_cell[{std::lround(p.x() * 2), std::lround(p.y() * 2)}] = p.z();
  std::size_t found = 0;
  for (const auto& p : listed.xyz) {
    const auto it = by_cell.find({std::lround(p.x() * 2), std::lround(p.y() * 2)});
    if (it != by_cell.end() && std::abs(it->second - p.z()) < 1e-3) ++found;
  }
  EXPECT_EQ(found, listed.size());
}

TEST(RealData, CrsAndUnits) {
  const cloud::PointCloud pc = ReadCloud(testing::DataFile("cross_source/pc.las"));
  EXPECT_EQ(pc.crs.epsg, 32616);
  EXPECT_DOUBLE_EQ(pc.crs.linear_unit_m, 1.0);

  const CloudSummary autzen = SummarizeCloud(testing::DataFile("lidar/autzen_trim.las"));
  EXPECT_FALSE(autzen.crs.wkt.empty());
  EXPECT_DOUBLE_EQ(autzen.crs.linear_unit_m, 0.3048);  // international feet

  const CloudSummary bmx = SummarizeCloud(testing::DataFile("lidar/autzen-bmx-2010.las"));
  EXPECT_EQ(bmx.crs.epsg, 2991);
  EXPECT_DOUBLE_EQ(bmx.crs.linear_unit_m, 1.0);
  EXPECT_NEAR(bmx.crs.vertical_unit_m, 1200.0 / 3937.0, 1e-12);  // US survey feet

  // An empty WKT record is no CRS.
  EXPECT_TRUE(SummarizeCloud(testing::DataFile("lidar/warsaw_small.las")).crs.Empty());
}

}  // namespace
}  // namespace lprnet::io
