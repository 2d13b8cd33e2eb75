// LAZ against an independent decoder: laz-perf (npm laz-perf@0.0.7, run by Node) must decode
// what lprnet writes to exactly the records lprnet compressed, and lprnet must decode LASzip's
// own pc.laz to pc.las's records. Fails, never skips, when Node or the package is missing.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <random>

#include "io/laz.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "lprnet/io/las.h"
#include "test_util.h"

namespace lprnet::io {
namespace {

using cloud::PointCloud;

std::vector<uint8_t> Records(const std::string& path) {
  LasReader reader(path);
  std::vector<uint8_t> all, part;
  while (reader.ReadRecords(part, 4096)) all.insert(all.end(), part.begin(), part.end());
  return all;
}

// laz-perf's decoding of a file, as raw records.
std::vector<uint8_t> LazPerfRecords(const std::string& laz, const std::string& scratch) {
  const std::string cmd = "LAZPERF_DIR='" LPRNET_LAZPERF_DIR "' node '" LPRNET_SOURCE_DIR
                          "/tests/tools/lazperf_decode.js' '" +
                          laz + "' '" + scratch + "' > /dev/null";
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(rc, 0) << "laz-perf could not decode " << laz << " (is Node installed and "
                   << "laz-perf@0.0.7 under " LPRNET_LAZPERF_DIR "? ./setup.sh installs both)";
  return testing::ReadBytes(scratch);
}

bool HasGps(int pf) { return pf == 1 || pf >= 3; }
bool HasRgb(int pf) { return pf == 2 || pf == 3 || pf == 5 || pf == 7 || pf == 8 || pf == 10; }
bool HasWave(int pf) { return pf == 4 || pf == 5 || pf == 9 || pf == 10; }

// A wave packet record (descriptor, offset, size, return point, x/y/z) as a digitiser writes
// them: packets back to back or repeated, with now and then a 32-bit or 64-bit jump.
template <typename U>
void AddWavePacket(PointCloud& c, std::size_t i, bool noisy, U& u) {
  uint8_t w[cloud::kWaveformBytes];
  const std::size_t prev = c.waveform.size();
  uint64_t offset = 60;
  uint32_t size = 256;
  if (prev) {
    std::memcpy(&offset, &c.waveform[prev - 28], 8);
    std::memcpy(&size, &c.waveform[prev - 20], 4);
  }
  const int kind = noisy ? u(0, 3) : (i % 7 == 0 ? 0 : 1);
  if (kind == 1) offset += size;
  if (kind == 2) offset += static_cast<uint64_t>(static_cast<int64_t>(u(-(1 << 30), 1 << 30)));
  if (kind == 3) offset = (static_cast<uint64_t>(u(1, 1 << 20)) << 32) | u(0, 1 << 30);
  size = noisy ? static_cast<uint32_t>(u(0, 1 << 30)) : 256u + 8u * (i % 3);
  w[0] = static_cast<uint8_t>(noisy ? u(0, 255) : 1 + (i / 1000) % 2);
  const float f[4] = {static_cast<float>(noisy ? u(-100000, 100000) : 1000 + (i % 40) * 5),
                      static_cast<float>(i % 11) * 1e-6f, -static_cast<float>(i % 13) * 1e-6f,
                      noisy ? static_cast<float>(u(-1000, 1000)) : 3.5e-5f};
  std::memcpy(w + 1, &offset, 8);
  std::memcpy(w + 9, &size, 4);
  std::memcpy(w + 13, f, 16);
  c.waveform.insert(c.waveform.end(), w, w + sizeof w);
}

// Points of the real survey pc.las carried into point format pf, plus a stretch of random
// values: smooth runs exercise the predictors, random ones every escape code (for formats 6-8
// the flags also hop between the four scanner channels).
PointCloud Mixed(int pf, std::size_t n, std::size_t extra) {
  const PointCloud real = ReadLas(testing::DataFile("cross_source/pc.las"));
  std::mt19937 rng(static_cast<unsigned>(pf * 31 + extra));
  auto u = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); };
  const bool ext = pf >= 6;
  PointCloud c;
  c.extra_bytes_stride = extra;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t k = i % real.size();
    const bool noisy = (i / 500) % 3 == 2;  // every third stretch of 500 is random
    c.xyz.push_back(noisy ? Eigen::Vector3d(real.xyz[k].x() + u(-5000, 5000) * 0.01,
                                            real.xyz[k].y() + u(-5000, 5000) * 0.01,
                                            real.xyz[k].z() + u(-100, 100))
                          : real.xyz[k]);
    c.intensity.push_back(noisy ? static_cast<uint16_t>(u(0, 65535)) : real.intensity[k]);
    c.return_number.push_back(noisy ? static_cast<uint8_t>(u(0, ext ? 15 : 7))
                                    : real.return_number[k]);
    c.number_of_returns.push_back(noisy ? static_cast<uint8_t>(u(0, ext ? 15 : 7))
                                        : real.number_of_returns[k]);
    c.classification.push_back(noisy ? static_cast<uint8_t>(u(0, ext ? 255 : 31))
                                     : real.classification[k]);
    uint8_t flags = real.flags[k];
    if (noisy) flags = static_cast<uint8_t>(ext ? u(0, 255) : (u(0, 7) | (u(0, 3) << 6)));
    if (ext && !noisy) flags |= static_cast<uint8_t>(((i / 97) % 4) << 4);  // channel runs
    c.flags.push_back(flags);
    c.scan_angle_deg.push_back(noisy ? static_cast<float>(u(-90, 90)) : real.scan_angle_deg[k]);
    c.user_data.push_back(noisy ? static_cast<uint8_t>(u(0, 255)) : real.user_data[k]);
    c.point_source_id.push_back(noisy ? static_cast<uint16_t>(u(0, 65535))
                                      : real.point_source_id[k]);
    if (HasGps(pf)) {
      // Runs of repeated, regular, jumping and wildly different times.
      const double t = real.gps_time[k];
      c.gps_time.push_back(!noisy         ? t
                           : u(0, 3) == 0 ? t
                           : u(0, 1)      ? t + u(-9, 9) * 1e6
                                          : u(0, 1 << 30));
    }
    if (HasRgb(pf)) {
      auto rgb = real.rgb[k];
      if (noisy) {
        const auto v = static_cast<uint16_t>(u(0, 65535));
        rgb = u(0, 1) ? std::array<uint16_t, 3>{v, v, v}
                      : std::array<uint16_t, 3>{v, static_cast<uint16_t>(u(0, 65535)),
                                                static_cast<uint16_t>(u(0, 255))};
      }
      c.rgb.push_back(rgb);
    }
    if (HasWave(pf)) AddWavePacket(c, i, noisy, u);
    if (pf == 8 || pf == 10)
      c.nir.push_back(noisy ? static_cast<uint16_t>(u(0, 65535)) : real.intensity[k]);
    for (std::size_t b = 0; b < extra; ++b) {
      c.extra_bytes.push_back(static_cast<uint8_t>(noisy ? u(0, 255) : (i / 50 + b) & 0xFF));
    }
  }
  return c;
}

LasWriteOptions Options(int pf, bool compress, uint32_t chunk) {
  LasWriteOptions o;
  o.point_format = pf;
  o.compress = compress;
  o.laz_chunk_size = chunk;
  o.scale = {0.01, 0.01, 0.01};
  o.auto_offset = false;
  o.offset = {400000, 4300000, 0};
  return o;
}

struct Case {
  int pf;
  std::size_t extra, points;
  uint32_t chunk;
};

class LazWrite : public ::testing::TestWithParam<Case> {};

TEST_P(LazWrite, LazPerfAndLprnetDecodeTheRecordsLprnetCompressed) {
  const Case k = GetParam();
  testing::TempDir dir;
  const PointCloud c = Mixed(k.pf, k.points, k.extra);
  WriteLas(dir.File("ref.las"), c, Options(k.pf, false, k.chunk));
  WriteLas(dir.File("out.laz"), c, Options(k.pf, true, k.chunk));
  const std::vector<uint8_t> expected = Records(dir.File("ref.las"));
  ASSERT_EQ(expected.size(), k.points * (LasMinRecordLength(k.pf) + k.extra));

  LasReader reader(dir.File("out.laz"));
  EXPECT_TRUE(reader.compressed());
  EXPECT_EQ(reader.metadata().header.point_format, k.pf);
  EXPECT_TRUE(Records(dir.File("out.laz")) == expected) << "lprnet's own decoding differs";
  EXPECT_TRUE(LazPerfRecords(dir.File("out.laz"), dir.File("lazperf.bin")) == expected)
      << "laz-perf's decoding differs";
}

INSTANTIATE_TEST_SUITE_P(
    Formats, LazWrite,
    ::testing::Values(Case{0, 0, 1, 50000}, Case{0, 0, 3000, 50000}, Case{0, 3, 7000, 1000},
                      Case{1, 0, 7000, 1000}, Case{1, 2, 3000, 50000}, Case{3, 0, 1, 50000},
                      Case{3, 0, 7000, 1000}, Case{3, 4, 3000, 50000}, Case{6, 0, 1, 50000},
                      Case{6, 0, 7000, 1000}, Case{6, 3, 3000, 50000}, Case{7, 0, 7000, 1000},
                      Case{7, 2, 3000, 50000}, Case{8, 0, 7000, 1000}, Case{8, 5, 2, 50000}),
    [](const ::testing::TestParamInfo<Case>& i) {
      return "pf" + std::to_string(i.param.pf) + "_extra" + std::to_string(i.param.extra) + "_n" +
             std::to_string(i.param.points) + "_chunk" + std::to_string(i.param.chunk);
    });

TEST(Laz, LaszipsPcLazDecodesToPcLasRecords) {
  const std::string laz = testing::DataFile("cross_source/pc.laz");
  const std::vector<uint8_t> expected = Records(testing::DataFile("cross_source/pc.las"));
  ASSERT_EQ(expected.size(), 222224u * 34);
  EXPECT_TRUE(Records(laz) == expected);
  // The oracle agrees on LASzip's own file too.
  testing::TempDir dir;
  EXPECT_TRUE(LazPerfRecords(laz, dir.File("lazperf.bin")) == expected);
}

// Every real survey in tests/data (formats 2, 3 and LAS 1.4 format 7), and pc.las carried into
// the layered formats 7 and 8: written as LAZ, laz-perf decodes the original records. (Real
// GPS sequences found a wrong model size that the mixed cases passed by luck.)
TEST(Laz, RealSurveysRoundTripThroughLazPerf) {
  testing::TempDir dir;
  for (const char* name :
       {"lidar/autzen-bmx-2010.las", "lidar/autzen-bmx-2023.las", "lidar/autzen_trim.las",
        "lidar/warsaw_small.las", "lidar/Haus29_ID04_FWF_V13_amp.las", "cross_source/pc.las"}) {
    LasMetadata meta;
    const std::string las = testing::DataFile(name);
    const PointCloud c = ReadCloud(las, {}, &meta);
    WriteCloud(dir.File("real.laz"), c, &meta);
    const std::vector<uint8_t> expected = Records(las);
    EXPECT_TRUE(LazPerfRecords(dir.File("real.laz"), dir.File("real.bin")) == expected) << name;
    EXPECT_TRUE(Records(dir.File("real.laz")) == expected) << name;
  }
  const PointCloud pc = ReadLas(testing::DataFile("cross_source/pc.las"));
  for (int pf : {7, 8}) {
    WriteLas(dir.File("ref.las"), pc, Options(pf, false, 50000));
    WriteLas(dir.File("pc.laz"), pc, Options(pf, true, 50000));
    EXPECT_TRUE(LazPerfRecords(dir.File("pc.laz"), dir.File("pc.bin")) ==
                Records(dir.File("ref.las")))
        << "pc.las as format " << pf;
  }
}

TEST(Laz, EveryReaderEntryPointTakesLaz) {
  const PointCloud a = ReadCloud(testing::DataFile("cross_source/pc.laz"));
  const PointCloud b = ReadCloud(testing::DataFile("cross_source/pc.las"));
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.xyz, b.xyz);
  EXPECT_EQ(a.gps_time, b.gps_time);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.crs.epsg, b.crs.epsg);
  ReadOptions thin;
  thin.every = 10;
  EXPECT_EQ(ReadCloud(testing::DataFile("cross_source/pc.laz"), thin).xyz,
            ReadCloud(testing::DataFile("cross_source/pc.las"), thin).xyz);
  const CloudSummary s = SummarizeCloud(testing::DataFile("cross_source/pc.laz"));
  EXPECT_EQ(s.format, Format::kLaz);
  EXPECT_EQ(s.points, 222224u);
  EXPECT_STREQ(FormatName(s.format), "laz");
}

TEST(Laz, ConversionKeepsScaleOffsetAndRecords) {
  testing::TempDir dir;
  LasMetadata meta;
  const PointCloud c = ReadCloud(testing::DataFile("cross_source/pc.las"), {}, &meta);
  WriteCloud(dir.File("out.las"), c, &meta);
  WriteCloud(dir.File("out.laz"), c, &meta);
  const std::vector<uint8_t> expected = Records(testing::DataFile("cross_source/pc.las"));
  EXPECT_TRUE(Records(dir.File("out.las")) == expected);
  EXPECT_TRUE(Records(dir.File("out.laz")) == expected);
  LasReader laz(dir.File("out.laz"));
  EXPECT_EQ(laz.metadata().header.scale, meta.header.scale);
  EXPECT_EQ(laz.metadata().header.offset, meta.header.offset);
  // The same records compress like LASzip's own file (374 447 bytes): same coder, same models.
  const auto size = std::filesystem::file_size(dir.File("out.laz"));
  EXPECT_LE(static_cast<double>(size), 374447 * 1.02);
  // Another scale on request re-quantises.
  WriteOptions cm;
  cm.scale = std::array<double, 3>{0.01, 0.01, 0.01};
  WriteCloud(dir.File("cm.laz"), c, &meta, cm);
  EXPECT_EQ(LasReader(dir.File("cm.laz")).metadata().header.scale[0], 0.01);
}

// A LAZ file of `chunks` chunks of 1000 points (format 3).
std::vector<uint8_t> ManyChunks(const testing::TempDir& dir, int chunks) {
  const PointCloud c = Mixed(3, 1000 * chunks, 0);
  WriteLas(dir.File("many.laz"), c, Options(3, true, 1000));
  return testing::ReadBytes(dir.File("many.laz"));
}

std::string OpenAndReadAll(const std::vector<uint8_t>& bytes) {
  try {
    LasReadOptions o;
    o.resolve_crs = false;
    LasReader reader(bytes.data(), bytes.size(), o);
    PointCloud chunk;
    while (reader.ReadChunk(chunk, 777) > 0) {
    }
  } catch (const IoError& e) {
    return e.what();
  }
  return "";
}

// Variable chunks (COPC and LASzip's -chunk_size 0 write them): the VLR says 0xFFFFFFFF and the
// table carries each chunk's point count. The same chunks, so the same records.
TEST(Laz, VariableChunkTablesAreRead) {
  testing::TempDir dir;
  for (int pf : {3, 7}) {
    const PointCloud c = Mixed(pf, 2500, 0);
    WriteLas(dir.File("fixed.laz"), c, Options(pf, true, 1000));
    std::vector<uint8_t> bytes = testing::ReadBytes(dir.File("fixed.laz"));
    const std::vector<uint8_t> expected = Records(dir.File("fixed.laz"));
    LasReader reader(bytes.data(), bytes.size());
    const uint64_t points = reader.metadata().header.offset_to_points;
    uint64_t table = 0;
    std::memcpy(&table, bytes.data() + points, 8);
    const std::vector<laz::Chunk> chunks = laz::ParseChunkTable(
        bytes.data() + table, bytes.size() - table, points + 8, table, 1000, 2500);
    ASSERT_EQ(chunks.size(), 3u);
    const std::vector<uint8_t> vlr = laz::LaszipVlrData(pf, 0, 1000);
    auto at = std::search(bytes.begin(), bytes.end(), vlr.begin(), vlr.end());
    ASSERT_NE(at, bytes.end());
    const uint32_t variable = laz::kVariableChunks;
    std::memcpy(&*(at + 12), &variable, 4);
    const std::vector<uint8_t> forged = laz::ChunkTableBytes(chunks, true);
    bytes.resize(table);
    bytes.insert(bytes.end(), forged.begin(), forged.end());
    testing::WriteBytes(dir.File("variable.laz"), bytes);
    EXPECT_TRUE(Records(dir.File("variable.laz")) == expected) << pf;
    EXPECT_TRUE(LazPerfRecords(dir.File("variable.laz"), dir.File("v.bin")) == expected) << pf;
  }
}

// A few kilobytes may not claim hundreds of millions of points (the reader would allocate
// them): a table promising more points than any coder packs into its bytes is refused.
TEST(Laz, ImplausiblyDenseChunksAreRefusedAtOpen) {
  testing::TempDir dir;
  WriteLas(dir.File("f.laz"), Mixed(3, 2500, 0), Options(3, true, 1000));
  std::vector<uint8_t> bytes = testing::ReadBytes(dir.File("f.laz"));
  LasReader reader(bytes.data(), bytes.size());
  const uint64_t points = reader.metadata().header.offset_to_points;
  uint64_t table = 0;
  std::memcpy(&table, bytes.data() + points, 8);
  std::vector<laz::Chunk> chunks = laz::ParseChunkTable(bytes.data() + table, bytes.size() - table,
                                                        points + 8, table, 1000, 2500);
  const std::vector<uint8_t> vlr = laz::LaszipVlrData(3, 0, 1000);
  auto at = std::search(bytes.begin(), bytes.end(), vlr.begin(), vlr.end());
  ASSERT_NE(at, bytes.end());
  const uint32_t variable = laz::kVariableChunks;
  std::memcpy(&*(at + 12), &variable, 4);
  chunks[0].points = 200'000'000;
  const uint32_t total = 200'000'000 + 1500;
  std::memcpy(bytes.data() + 107, &total, 4);  // the legacy point count of LAS 1.2
  const std::vector<uint8_t> forged = laz::ChunkTableBytes(chunks, true);
  bytes.resize(table);
  bytes.insert(bytes.end(), forged.begin(), forged.end());
  const std::string why = OpenAndReadAll(bytes);
  EXPECT_NE(why.find("LAZ chunk 1 claims 200000000 points in"), std::string::npos) << why;
}

TEST(Laz, TruncatedFileIsRefusedAtOpen) {
  testing::TempDir dir;
  std::vector<uint8_t> bytes = ManyChunks(dir, 4);
  bytes.resize(bytes.size() * 6 / 10);
  EXPECT_NE(OpenAndReadAll(bytes).find("chunk table offset"), std::string::npos)
      << OpenAndReadAll(bytes);
}

TEST(Laz, ShortChunkIsNamedWithItsByteOffset) {
  testing::TempDir dir;
  std::vector<uint8_t> bytes = ManyChunks(dir, 3);
  LasReader reader(bytes.data(), bytes.size());
  const uint64_t first_chunk = reader.metadata().header.offset_to_points + 8;
  uint64_t table = 0;
  std::memcpy(&table, bytes.data() + reader.metadata().header.offset_to_points, 8);
  // Forge a table claiming chunk 2 ends 40 bytes early and chunk 3 starts there.
  std::vector<laz::Chunk> chunks = laz::ParseChunkTable(bytes.data() + table, bytes.size() - table,
                                                        first_chunk, table, 1000, 3000);
  ASSERT_EQ(chunks.size(), 3u);
  chunks[1].bytes -= 40;
  chunks[2].bytes += 40;
  const std::vector<uint8_t> forged = laz::ChunkTableBytes(chunks, false);
  bytes.resize(table);
  bytes.insert(bytes.end(), forged.begin(), forged.end());
  const std::string why = OpenAndReadAll(bytes);
  EXPECT_NE(why.find("LAZ chunk 2 of 3"), std::string::npos) << why;
  // Reading on after the error repeats it instead of handing out chunk 3's points.
  LasReader broken(bytes.data(), bytes.size());
  std::vector<uint8_t> records;
  EXPECT_THROW(broken.ReadRecords(records, 3000), IoError);
  EXPECT_THROW(broken.ReadRecords(records, 1000), IoError);
  EXPECT_NE(why.find("byte offset " + std::to_string(chunks[1].offset)), std::string::npos) << why;
  EXPECT_NE(why.find("ends before"), std::string::npos) << why;
}

TEST(Laz, BrokenLayerSizesAreNamed) {
  testing::TempDir dir;
  const PointCloud c = Mixed(7, 2500, 0);
  WriteLas(dir.File("l.laz"), c, Options(7, true, 1000));
  std::vector<uint8_t> bytes = testing::ReadBytes(dir.File("l.laz"));
  LasReader reader(bytes.data(), bytes.size());
  const uint64_t first = reader.metadata().header.offset_to_points + 8;
  // The first chunk: 36 raw bytes, the point count, then the layer sizes; claim a huge one.
  const uint32_t huge = 0x7FFFFFFF;
  std::memcpy(bytes.data() + first + 36 + 4 + 4, &huge, 4);
  const std::string why = OpenAndReadAll(bytes);
  EXPECT_NE(why.find("LAZ chunk 1 of 3"), std::string::npos) << why;
  EXPECT_NE(why.find("runs past the end of the chunk"), std::string::npos) << why;
}

// Wave packet formats: laz-perf has no wave packet support, so these check lprnet against
// itself (the items follow LASzip's WAVEPACKET13 v1 / WAVEPACKET14 v3 description) and that
// the chunk stays small where packets follow one another.
class LazWave : public ::testing::TestWithParam<Case> {};

TEST_P(LazWave, LprnetDecodesTheRecordsItCompressed) {
  const Case k = GetParam();
  testing::TempDir dir;
  const PointCloud c = Mixed(k.pf, k.points, k.extra);
  WriteLas(dir.File("ref.las"), c, Options(k.pf, false, k.chunk));
  WriteLas(dir.File("out.laz"), c, Options(k.pf, true, k.chunk));
  const std::vector<uint8_t> expected = Records(dir.File("ref.las"));
  ASSERT_EQ(expected.size(), k.points * (LasMinRecordLength(k.pf) + k.extra));
  EXPECT_TRUE(Records(dir.File("out.laz")) == expected) << "lprnet's own decoding differs";
  const PointCloud back = ReadLas(dir.File("out.laz"));
  EXPECT_TRUE(back.waveform == c.waveform);
}

INSTANTIATE_TEST_SUITE_P(Formats, LazWave,
                         ::testing::Values(Case{4, 0, 1, 50000}, Case{4, 0, 7000, 1000},
                                           Case{5, 2, 3000, 50000}, Case{9, 0, 7000, 1000},
                                           Case{9, 3, 2, 50000}, Case{10, 0, 7000, 1000},
                                           Case{10, 1, 3000, 50000}),
                         [](const ::testing::TestParamInfo<Case>& i) {
                           return "pf" + std::to_string(i.param.pf) + "_extra" +
                                  std::to_string(i.param.extra) + "_n" +
                                  std::to_string(i.param.points) + "_chunk" +
                                  std::to_string(i.param.chunk);
                         });

TEST(Laz, BackToBackWavePacketsCompressToAFewBitsEach) {
  testing::TempDir dir;
  for (int pf : {4, 9}) {
    PointCloud c = Mixed(pf == 4 ? 1 : 6, 1000, 0);
    c.waveform.clear();
    for (std::size_t i = 0; i < c.size(); ++i) {
      uint8_t w[cloud::kWaveformBytes] = {1};
      const uint64_t offset = 60 + 256 * i;
      const uint32_t size = 256;
      std::memcpy(w + 1, &offset, 8);
      std::memcpy(w + 9, &size, 4);
      c.waveform.insert(c.waveform.end(), w, w + sizeof w);
    }
    WriteLas(dir.File("a.laz"), c, Options(pf, true, 50000));
    WriteLas(
        dir.File("b.laz"),
        [&] {
          PointCloud d = c;
          d.waveform.clear();
          return d;
        }(),
        Options(pf == 4 ? 1 : 6, true, 50000));
    const auto with = testing::ReadBytes(dir.File("a.laz")).size();
    const auto without = testing::ReadBytes(dir.File("b.laz")).size();
    EXPECT_LT(with, without + 1000 * 1) << "point format " << pf;  // < 8 bits a packet
    EXPECT_TRUE(ReadLas(dir.File("a.laz")).waveform == c.waveform);
    // One packet repeated: the layered format then stores no wave layer at all.
    for (std::size_t i = 1; i < c.size(); ++i) {
      std::memcpy(&c.waveform[i * cloud::kWaveformBytes], c.waveform.data(), cloud::kWaveformBytes);
    }
    WriteLas(dir.File("c.laz"), c, Options(pf, true, 50000));
    EXPECT_TRUE(ReadLas(dir.File("c.laz")).waveform == c.waveform);
  }
}

TEST(Laz, UnsupportedVariantsSayWhat) {
  testing::TempDir dir;
  // A file whose VLR names the legacy version-1 compressor.
  const PointCloud c = Mixed(3, 100, 0);
  WriteLas(dir.File("v1.laz"), c, Options(3, true, 1000));
  std::vector<uint8_t> bytes = testing::ReadBytes(dir.File("v1.laz"));
  const std::vector<uint8_t> vlr = laz::LaszipVlrData(3, 0, 1000);
  auto at = std::search(bytes.begin(), bytes.end(), vlr.begin(), vlr.end());
  ASSERT_NE(at, bytes.end());
  at[34 + 4] = 1;  // POINT10's version
  const std::string why = OpenAndReadAll(bytes);
  EXPECT_NE(why.find("version 1"), std::string::npos) << why;
}

}  // namespace
}  // namespace lprnet::io
