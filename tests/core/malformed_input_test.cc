// Each kind of broken input is refused with its own clear message, without crashing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "lprnet/io/atomic_file.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "lprnet/io/las.h"
#include "test_util.h"

namespace lprnet::io {
namespace {

// Reads path and returns the IoError message ("" if it was read without error).
std::string ErrorOf(const std::string& path) {
  try {
    ReadCloud(path);
  } catch (const IoError& e) {
    return e.what();
  }
  return "";
}

// A valid little LAS 1.2 file of 10 PF1 points, as bytes, to be broken by each test.
std::vector<uint8_t> ValidLas(const testing::TempDir& dir) {
  cloud::PointCloud c;
  for (int i = 0; i < 10; ++i) c.xyz.emplace_back(i, 2 * i, 3 * i);
  c.gps_time.assign(10, 1.0);
  const std::string path = dir.File("valid.las");
  LasWriteOptions o;
  o.version_minor = 2;
  WriteLas(path, c, o);
  return testing::ReadBytes(path);
}

template <typename T>
void Poke(std::vector<uint8_t>& b, std::size_t offset, T value) {
  std::memcpy(b.data() + offset, &value, sizeof(T));
}

class Malformed : public ::testing::Test {
 protected:
  std::string Broken(std::vector<uint8_t> bytes, const std::string& name = "broken.las") {
    const std::string path = dir_.File(name);
    testing::WriteBytes(path, bytes);
    return ErrorOf(path);
  }
  testing::TempDir dir_;
};

#define EXPECT_MESSAGE(msg, fragment) \
  EXPECT_NE((msg).find(fragment), std::string::npos) << "message was: " << (msg)

TEST_F(Malformed, ValidBaselineReads) { EXPECT_EQ(Broken(ValidLas(dir_)), ""); }

TEST_F(Malformed, EmptyFile) {
  EXPECT_MESSAGE(Broken({}), "file is empty");
  EXPECT_MESSAGE(Broken({}, "e.ply"), "file is empty");
  EXPECT_MESSAGE(Broken({}, "e.pcd"), "file is empty");
  EXPECT_MESSAGE(Broken({}, "e.xyz"), "no points");
}

TEST_F(Malformed, TruncatedHeader) {
  auto b = ValidLas(dir_);
  b.resize(100);
  EXPECT_MESSAGE(Broken(b), "truncated header");
}

TEST_F(Malformed, NotLas) {
  EXPECT_MESSAGE(Broken(std::vector<uint8_t>(300, 'x')), "no 'LASF' signature");
}

TEST_F(Malformed, PointCountLargerThanFile) {
  auto b = ValidLas(dir_);
  Poke<uint32_t>(b, 107, 1000000);
  EXPECT_MESSAGE(Broken(b), "promises 1000000 points");
}

TEST_F(Malformed, RecordLengthTooSmall) {
  auto b = ValidLas(dir_);
  Poke<uint16_t>(b, 105, 20);  // PF1 needs 28
  EXPECT_MESSAGE(Broken(b), "point record length 20 is smaller than point format 1 needs (28");
}

TEST_F(Malformed, DataOffsetPastEnd) {
  auto b = ValidLas(dir_);
  Poke<uint32_t>(b, 96, static_cast<uint32_t>(b.size() + 10));
  EXPECT_MESSAGE(Broken(b), "is past the end of the file");
}

TEST_F(Malformed, VlrRunsIntoPoints) {
  auto b = ValidLas(dir_);
  Poke<uint32_t>(b, 100, 3);  // claims VLRs where the points are
  EXPECT_MESSAGE(Broken(b), "runs past the start of the point data");
}

// A scale that turns int32 records into infinities (1e300) once reached PCL's NaN assertion.
TEST_F(Malformed, ScaleThatOverflowsCoordinates) {
  auto b = ValidLas(dir_);
  Poke<double>(b, 131, 1e300);  // x scale
  EXPECT_MESSAGE(Broken(b), "invalid scale/offset");
  b = ValidLas(dir_);
  Poke<double>(b, 139, 1e298);     // y scale: int32 x scale alone is finite (2e307) ...
  Poke<double>(b, 163, 1.79e308);  // ... and so is the offset, but not their sum
  EXPECT_MESSAGE(Broken(b), "invalid scale/offset");
}

// Found by the fuzzers: a header naming a column twice gave an attribute two values a point; a
// NaN class in a PLY was cast to an integer (undefined).
TEST_F(Malformed, FuzzerFindsInTextAndPly) {
  const std::string xyz = dir_.File("twice.xyz");
  testing::WriteText(xyz, "x y z gpstime time\n1 2 3 4 5\n");
  EXPECT_MESSAGE(ErrorOf(xyz), "once each");
  const std::string ply = dir_.File("nan.ply");
  testing::WriteText(ply,
                     "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                     "property float y\nproperty float z\nproperty float class\n"
                     "end_header\n1 2 3 nan\n");
  const cloud::PointCloud c = ReadCloud(ply);
  ASSERT_EQ(c.classification.size(), 1u);
  EXPECT_EQ(c.classification[0], 0);
}

// Small files written whole or not at all: a write that cannot happen leaves nothing.
TEST_F(Malformed, AtomicWriteToAMissingFolderLeavesNothing) {
  EXPECT_THROW(WriteFileAtomically(dir_.File("missing/report.json"), "{}"), IoError);
  EXPECT_TRUE(std::filesystem::is_empty(dir_.path()));
  WriteFileAtomically(dir_.File("report.json"), "{}");
  EXPECT_EQ(testing::ReadBytes(dir_.File("report.json")).size(), 2u);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir_.path()),
                          std::filesystem::directory_iterator()),
            1);
}

TEST_F(Malformed, UnsupportedVersionAndFormat) {
  auto b = ValidLas(dir_);
  b[25] = 7;
  EXPECT_MESSAGE(Broken(b), "unsupported LAS version 1.7");
  b = ValidLas(dir_);
  b[104] = 11;
  EXPECT_MESSAGE(Broken(b), "unsupported point data format 11");
}

TEST_F(Malformed, CompressionBitsWithoutLaszipAreRefused) {
  auto b = ValidLas(dir_);
  b[104] |= 0x80;  // LASzip marks compressed point formats with bit 7
  EXPECT_MESSAGE(Broken(b),
                 "broken.las': the header marks the points LAZ-compressed but there "
                 "is no LASzip VLR");
  b = ValidLas(dir_);
  b[104] |= 0x40;
  EXPECT_MESSAGE(Broken(b), "pre-LASzip compression");
  EXPECT_MESSAGE(Broken(b), "pdal translate");
}

TEST_F(Malformed, UnknownExtension) {
  EXPECT_MESSAGE(Broken(ValidLas(dir_), "cloud.foo"), "unsupported file extension '.foo'");
}

TEST_F(Malformed, NonFiniteText) {
  const std::string path = dir_.File("nan.xyz");
  testing::WriteText(path, "1 2 3\n4 nan 6\n");
  EXPECT_MESSAGE(ErrorOf(path), "line 2: coordinate 'nan' is not finite");
  testing::WriteText(path, "1,2,3\n4,5,inf\n");
  EXPECT_MESSAGE(ErrorOf(path), "line 2: coordinate 'inf' is not finite");
  testing::WriteText(path, "1 2 3\n4 five 6\n");
  EXPECT_MESSAGE(ErrorOf(path), "line 2: not a number");
  const std::string ply = dir_.File("nan.ply");
  testing::WriteText(ply,
                     "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                     "property float y\nproperty float z\nend_header\n1 2 3\n-inf 1 1\n");
  EXPECT_MESSAGE(ErrorOf(ply), "vertex 1: x is not finite");
}

TEST_F(Malformed, TruncatedPlyAndPcd) {
  const std::string ply = dir_.File("t.ply");
  testing::WriteText(ply,
                     "ply\nformat binary_little_endian 1.0\nelement vertex 5\n"
                     "property double x\nproperty double y\nproperty double z\nend_header\n"
                     "0123456789");
  EXPECT_MESSAGE(ErrorOf(ply), "need more bytes than the file holds");
  // A list element passes the size check, then a long list runs past the end.
  testing::WriteText(ply, std::string("ply\nformat binary_little_endian 1.0\nelement face 2\n"
                                      "property list uchar int v\nelement vertex 1\n"
                                      "property uchar x\nproperty uchar y\nproperty uchar z\n"
                                      "end_header\n\x01") +
                              std::string("\0\0\0\0", 4) + "\x05xyz");
  EXPECT_MESSAGE(ErrorOf(ply), "file ends in element 'vertex'");
  // A tiny file announcing 2^62 items used to spin forever (no bytes read per item).
  for (const char* junk : {"element junk 4611686018427387904\n",
                           "element junk 4611686018427387904\nproperty uchar a\n"}) {
    testing::WriteText(ply, std::string("ply\nformat binary_little_endian 1.0\n") + junk +
                                "element vertex 1\nproperty uchar x\nproperty uchar y\n"
                                "property uchar z\nend_header\nabc");
    const std::string why = ErrorOf(ply);
    EXPECT_TRUE(why.find("no properties") != std::string::npos ||
                why.find("need more bytes") != std::string::npos)
        << why;
  }
  const std::string pcd = dir_.File("t.pcd");
  testing::WriteText(pcd, "garbage\n");
  EXPECT_MESSAGE(ErrorOf(pcd), "not a readable PCD file");
}

// Found by pcd_fuzzer in PCL's reader, which allocated what a header declares; kept for ours.
TEST_F(Malformed, PcdDeclaredSizesMustFitTheFile) {
  const std::string head =
      "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
      "POINTS 3\nDATA binary_compressed\n";
  std::string compressed = head;
  const uint32_t sizes[2] = {8, 0x45560a74};  // 8 bytes unpacking to 1.16 GB
  compressed.append(reinterpret_cast<const char*>(sizes), 8).append(8, '\x07');
  const std::string pcd = dir_.File("c.pcd");
  testing::WriteText(pcd, compressed);
  EXPECT_MESSAGE(ErrorOf(pcd), "compressed block's sizes disagree");
  testing::WriteText(pcd,
                     "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1000000000\n"
                     "HEIGHT 1\nPOINTS 1000000000\nDATA ascii\n1 2 3\n");
  EXPECT_MESSAGE(ErrorOf(pcd), "fewer values than POINTS declares");
  testing::WriteText(pcd,
                     "FIELDS x y z\nFIELDS x\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
                     "DATA ascii\n1 2 3\n");
  EXPECT_MESSAGE(ErrorOf(pcd), "a second FIELDS line");
  // Sizes whose product wraps around 2^64 (a compressed block's declared size could then match
  // a small one while the points are copied far past it).
  testing::WriteText(pcd,
                     "FIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1099511627776\n"
                     "HEIGHT 1099511627776\nDATA binary_compressed\n");
  EXPECT_MESSAGE(ErrorOf(pcd), "WIDTH x HEIGHT is too large");
  testing::WriteText(pcd,
                     "FIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 4096\nWIDTH 1\n"
                     "POINTS 1\nDATA binary\n");
  EXPECT_EQ(ErrorOf(pcd).find("too large"), std::string::npos);  // 32 KiB records are fine
  std::string wide = "FIELDS x y z", size_line = "SIZE 8 8 8", types = "TYPE F F F",
              counts = "COUNT 1 1 1";
  for (int i = 0; i < 40; ++i) {
    wide += " a" + std::to_string(i);
    size_line += " 8";
    types += " F";
    counts += " 4096";
  }
  testing::WriteText(pcd, wide + "\n" + size_line + "\n" + types + "\n" + counts +
                              "\nWIDTH 1\nPOINTS 1\nDATA binary\n");
  EXPECT_MESSAGE(ErrorOf(pcd), "a point record above 1 MiB");
  // PCL parses on past DATA through keyword lines: binary bytes "COLUMNS..." redefined its
  // fields mid-read (use-after-free). Ours reads them as the data they are.
  std::string columns =
      "FIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA binary\n\nCOLUMNS a\n";
  columns.append(24, '\x01');
  testing::WriteText(pcd, columns);
  EXPECT_EQ(ReadCloud(pcd).size(), 1u);
  // A blank line inside the header made PCL stop there and read from offset 0 (a crash).
  testing::WriteText(pcd,
                     "# c\n \nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
                     "DATA ascii\n1 2 3\n");
  EXPECT_EQ(ReadCloud(pcd).size(), 1u);
}

// Found by pcd_fuzzer: a NaN intensity was cast to an integer (undefined), and an rgb field
// narrower than its 4 packed bytes was read past the record.
TEST_F(Malformed, PcdAttributesOfAnyBitsAreSafe) {
  const std::string pcd = dir_.File("a.pcd");
  const float values[4] = {1, 2, 3, std::nanf("")};
  std::string nan_intensity =
      "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nWIDTH 1\nPOINTS 1\nDATA binary\n";
  nan_intensity.append(reinterpret_cast<const char*>(values), sizeof values);
  testing::WriteText(pcd, nan_intensity);
  const cloud::PointCloud c = ReadCloud(pcd);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c.intensity.at(0), 0);
  std::string short_rgb =
      "FIELDS x y z rgb\nSIZE 4 4 4 1\nTYPE F F F U\nWIDTH 1\nPOINTS 1\nDATA binary\n";
  short_rgb.append(reinterpret_cast<const char*>(values), 13);
  testing::WriteText(pcd, short_rgb);
  EXPECT_MESSAGE(ErrorOf(pcd), "field 'rgb' is not 4 bytes");
  // Text values beyond an 8-byte integer field's range (2^63 - 1 rounds up out of it).
  testing::WriteText(pcd,
                     "FIELDS x y z label big\nSIZE 4 4 4 8 8\nTYPE F F F U I\nWIDTH 1\n"
                     "POINTS 1\nDATA ascii\n1 2 3 1e30 -1e30\n");
  EXPECT_EQ(ReadCloud(pcd).classification.at(0), 255);
}

// A little-endian TIFF of one float32 strip that declares w x h cells (GDAL reads missing
// strips of a sparse file as zeros, so a few bytes can declare billions of points).
std::string SparseTiff(uint32_t w, uint32_t h, uint32_t samples = 1) {
  std::string b("II*\0\x08\0\0\0", 8);
  auto put16 = [&](uint16_t v) { b.append(reinterpret_cast<const char*>(&v), 2); };
  auto put32 = [&](uint32_t v) { b.append(reinterpret_cast<const char*>(&v), 4); };
  const uint16_t tags[][2] = {{256, 4}, {257, 4}, {258, 3}, {259, 3}, {262, 3},
                              {273, 4}, {277, 3}, {278, 4}, {279, 4}, {339, 3}};
  const uint32_t values[] = {w, h, 32, 1, 1, 0, samples, h, 0, 3};
  put16(10);
  for (int i = 0; i < 10; ++i) {
    put16(tags[i][0]);
    put16(tags[i][1]);
    put32(1);
    put32(values[i]);
  }
  put32(0);
  return b;
}

TEST_F(Malformed, RastersLargerThanTheReaderTakesAreRefused) {
  const std::string tif = dir_.File("big.tif");
  testing::WriteText(tif, SparseTiff(4, 3));
  EXPECT_MESSAGE(ErrorOf(tif), "no geotransform");  // the writer above makes a readable TIFF
  testing::WriteText(tif, SparseTiff(70000, 1));
  EXPECT_MESSAGE(ErrorOf(tif), "larger than lprnet reads");
  testing::WriteText(tif, SparseTiff(20000, 20000));
  EXPECT_MESSAGE(ErrorOf(tif), "20000 x 20000 cells is larger than lprnet reads");
  // Few cells, but one strip of them interleaving 4000 float32 samples: 960 MB to decode.
  testing::WriteText(tif, SparseTiff(60000, 1, 4000));
  EXPECT_MESSAGE(ErrorOf(tif), "60000 x 1 cells x 4000 samples are larger than lprnet decodes");
}

TEST_F(Malformed, FailedWriteLeavesNothingBehind) {
  cloud::PointCloud c;
  c.xyz = {{0, 0, 0}, {1e12, 0, 0}};  // does not fit 32-bit integers at millimetres
  const std::string out = dir_.File("out.las");
  EXPECT_THROW(WriteLas(out, c), IoError);
  EXPECT_TRUE(std::filesystem::is_empty(dir_.path()));
}

}  // namespace
}  // namespace lprnet::io
