#include "lprnet/io/las.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <future>
#include <limits>
#include <stdexcept>

#include "byte_io.h"
#include "laz.h"
#include "lprnet/cloud/parallel.h"
#include "lprnet/io/crs.h"
#include "lprnet/io/error.h"

namespace lprnet::io {
namespace {

using detail::Get;
using detail::Put;

constexpr std::size_t kVlrHeaderSize = 54;
constexpr std::size_t kEvlrHeaderSize = 60;
constexpr std::size_t kMinRecordLength[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

// Byte offsets of the optional fields of one point format (-1 = absent).
struct Layout {
  bool extended;  // formats 6-10
  int gps = -1, rgb = -1, nir = -1, wave = -1;
  std::size_t min_length;
};

Layout LayoutOf(int pf) {
  Layout l{pf >= 6, -1, -1, -1, -1, kMinRecordLength[pf]};
  switch (pf) {
    case 0:
      break;
    case 1:
      l.gps = 20;
      break;
    case 2:
      l.rgb = 20;
      break;
    case 3:
      l.gps = 20;
      l.rgb = 28;
      break;
    case 4:
      l.gps = 20;
      l.wave = 28;
      break;
    case 5:
      l.gps = 20;
      l.rgb = 28;
      l.wave = 34;
      break;
    case 6:
      l.gps = 22;
      break;
    case 7:
      l.gps = 22;
      l.rgb = 30;
      break;
    case 8:
      l.gps = 22;
      l.rgb = 30;
      l.nir = 36;
      break;
    case 9:
      l.gps = 22;
      l.wave = 30;
      break;
    case 10:
      l.gps = 22;
      l.rgb = 30;
      l.nir = 36;
      l.wave = 38;
      break;
    default:
      break;
  }
  return l;
}

std::string FixedString(const uint8_t* p, std::size_t n) {
  std::size_t len = 0;
  while (len < n && p[len] != 0) ++len;
  return std::string(reinterpret_cast<const char*>(p), len);
}

void PutFixedString(uint8_t* p, std::size_t n, const std::string& s) {
  std::memset(p, 0, n);
  std::memcpy(p, s.data(), std::min(n, s.size()));
}

// Random access to the bytes of a LAS image, from a file descriptor or from memory.
class Source {
 public:
  virtual ~Source() = default;
  virtual uint64_t size() const = 0;
  // Reads exactly n bytes at offset; the caller has checked the range against size().
  virtual void Read(uint64_t offset, void* dst, std::size_t n) = 0;
};

class FileSource final : public Source {
 public:
  explicit FileSource(const std::string& path) : path_(path) {
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw IoError("cannot open '" + path + "': " + std::strerror(errno));
    struct stat st {};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
      ::close(fd_);
      throw IoError("'" + path + "' is not a regular file");
    }
    size_ = static_cast<uint64_t>(st.st_size);
    ::posix_fadvise(fd_, 0, 0, POSIX_FADV_SEQUENTIAL);
  }
  ~FileSource() override { ::close(fd_); }
  uint64_t size() const override { return size_; }
  void Read(uint64_t offset, void* dst, std::size_t n) override {
    auto* out = static_cast<uint8_t*>(dst);
    while (n > 0) {
      const ssize_t got = ::pread(fd_, out, n, static_cast<off_t>(offset));
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) {
        throw IoError("reading '" + path_ + "' failed at byte " + std::to_string(offset) +
                      (got < 0 ? std::string(": ") + std::strerror(errno) : ": unexpected end"));
      }
      out += got;
      offset += static_cast<uint64_t>(got);
      n -= static_cast<std::size_t>(got);
    }
  }

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

class MemorySource final : public Source {
 public:
  MemorySource(const uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  uint64_t size() const override { return size_; }
  void Read(uint64_t offset, void* dst, std::size_t n) override {
    std::memcpy(dst, data_ + offset, n);
  }

 private:
  const uint8_t* data_;
  std::size_t size_;
};

cloud::Crs CrsFromVlrs(const std::vector<LasVlr>& vlrs, bool resolve) {
  cloud::Crs from_keys;
  std::string wkt;
  for (const auto& v : vlrs) {
    if (v.user_id != "LASF_Projection") continue;
    if (v.record_id == 2112 && wkt.empty()) {
      wkt = FixedString(v.data.data(), v.data.size());
      // Some writers store an empty or quoted-empty string: that is no CRS.
      if (wkt.find('[') == std::string::npos) wkt.clear();
    } else if (v.record_id == 34735) {
      std::vector<uint16_t> keys(v.data.size() / 2);
      if (!keys.empty()) std::memcpy(keys.data(), v.data.data(), keys.size() * 2);
      from_keys = CrsFromGeoKeys(keys);
    }
  }
  cloud::Crs crs = from_keys;
  if (!wkt.empty()) {
    crs.wkt = wkt;
    // The WKT decides; GeoKey units are kept only as a fallback if PROJ cannot read it.
    if (resolve) {
      cloud::Crs parsed;
      parsed.wkt = wkt;
      if (ResolveCrs(parsed)) crs = parsed;
    }
  } else if (resolve && crs.epsg != 0) {
    const cloud::Crs keys_only = crs;
    ResolveCrs(crs);
    if (keys_only.linear_unit_name.size()) {  // explicit GeoKey units override defaults
      crs.linear_unit_m = keys_only.linear_unit_m;
      crs.linear_unit_name = keys_only.linear_unit_name;
    }
  }
  return crs;
}

}  // namespace

std::string LazAdvice() {
  return "lprnet reads LAZ with point-wise (formats 0-3) and layered (formats 6-8) LASzip "
         "compressors; for anything else decompress it first, e.g. `laszip -i in.laz -o "
         "out.las` (LAStools) or `pdal translate in.laz out.las`";
}

std::size_t LasMinRecordLength(int point_format) {
  if (point_format < 0 || point_format > 10) return 0;
  return kMinRecordLength[point_format];
}

struct LasReader::Impl {
  std::unique_ptr<Source> source;
  std::string name;
  LasReadOptions options;
  LasMetadata meta;
  cloud::Crs crs;
  Layout layout{};
  uint64_t next = 0;
  std::vector<uint8_t> buffer;
  // LAZ: the chunks, the next one to decode, and decoded records not handed out yet.
  bool compressed = false;
  laz::LaszipVlr laz;
  std::vector<laz::Chunk> chunks;
  std::vector<uint8_t> staged;
  std::size_t staged_at = 0;
  // The next batch decodes while this one is handed out (declared last: a batch in flight is
  // waited for before anything it reads is destroyed).
  std::string broken;  // the error of a corrupt chunk, repeated by every later read
  std::size_t ahead_end = 0;
  std::future<std::vector<uint8_t>> ahead;

  [[noreturn]] void Fail(const std::string& why) const { throw IoError("'" + name + "': " + why); }

  void Parse();
  void ParseLaz();
  // Copies the next n records (n * record_length bytes) into dst.
  void ReadRecords(std::size_t n, uint8_t* dst);
  // Makes the batch in flight `staged` and starts the next one.
  void DecodeBatch();
  // Starts decoding the next chunks (one per thread) in the background.
  void Launch();
  // Decodes chunks [first, end) on all threads into one buffer of records.
  std::vector<uint8_t> DecodeChunks(std::size_t first, std::size_t end) const;
  // Attributes this file's points carry, and those a read with these options fills.
  uint32_t FileAttributes() const;
  uint32_t AttributeSet() const;
  // Decodes up to max_points next points into out[at..], which Allocate() has shaped; returns
  // how many (LAZ stops at the end of a decoded batch).
  std::size_t Decode(cloud::PointCloud& out, std::size_t at, std::size_t max_points);
  std::size_t ReadChunk(cloud::PointCloud& out, std::size_t max_points);
};

void LasReader::Impl::Parse() {
  const uint64_t file_size = source->size();
  if (file_size == 0) Fail("file is empty");
  uint8_t h[375] = {};
  const std::size_t first = static_cast<std::size_t>(std::min<uint64_t>(file_size, sizeof(h)));
  source->Read(0, h, first);
  if (first < 4 || std::memcmp(h, "LASF", 4) != 0) Fail("not a LAS file (no 'LASF' signature)");
  if (first < 227) {
    Fail("truncated header: the file has " + std::to_string(file_size) +
         " bytes, a LAS header needs at least 227");
  }
  LasHeader& hd = meta.header;
  hd.file_source_id = Get<uint16_t>(h + 4);
  hd.global_encoding = Get<uint16_t>(h + 6);
  std::memcpy(hd.guid.data(), h + 8, 16);
  hd.version_major = h[24];
  hd.version_minor = h[25];
  if (hd.version_major != 1 || hd.version_minor > 4) {
    Fail("unsupported LAS version " + std::to_string(hd.version_major) + "." +
         std::to_string(hd.version_minor) + " (1.0-1.4 are supported)");
  }
  if (hd.version_minor == 0) hd.global_encoding = 0;  // 1.0 has a reserved field here
  hd.system_id = FixedString(h + 26, 32);
  hd.software = FixedString(h + 58, 32);
  hd.creation_day = Get<uint16_t>(h + 90);
  hd.creation_year = Get<uint16_t>(h + 92);
  hd.header_size = Get<uint16_t>(h + 94);
  hd.offset_to_points = Get<uint32_t>(h + 96);
  hd.vlr_count = Get<uint32_t>(h + 100);
  const uint8_t raw_format = h[104];
  hd.record_length = Get<uint16_t>(h + 105);
  const uint32_t legacy_count = Get<uint32_t>(h + 107);
  for (int i = 0; i < 5; ++i) hd.points_by_return[i] = Get<uint32_t>(h + 111 + 4 * i);
  for (int i = 0; i < 3; ++i) {
    hd.scale[i] = Get<double>(h + 131 + 8 * i);
    hd.offset[i] = Get<double>(h + 155 + 8 * i);
    hd.max[i] = Get<double>(h + 179 + 16 * i);
    hd.min[i] = Get<double>(h + 187 + 16 * i);
  }

  // Bit 7 marks LASzip compression; bit 6 an older compression nobody writes any more.
  if (raw_format & 0x40)
    Fail("the file uses a pre-LASzip compression (point format bit 6); " + LazAdvice());
  compressed = (raw_format & 0x80) != 0;
  hd.point_format = raw_format & 0x3F;
  if (hd.point_format > 10) {
    Fail("unsupported point data format " + std::to_string(hd.point_format) +
         " (formats 0-10 are supported)");
  }
  const std::size_t required_header = hd.version_minor >= 4   ? 375
                                      : hd.version_minor == 3 ? 235
                                                              : 227;
  if (hd.header_size < required_header) {
    Fail("header size " + std::to_string(hd.header_size) + " is smaller than LAS 1." +
         std::to_string(hd.version_minor) + " requires (" + std::to_string(required_header) + ")");
  }
  if (file_size < hd.header_size) {
    Fail("truncated header: the header declares " + std::to_string(hd.header_size) +
         " bytes, the file has " + std::to_string(file_size));
  }
  hd.point_count = legacy_count;
  if (hd.version_minor >= 3) hd.waveform_start = Get<uint64_t>(h + 227);
  if (hd.version_minor >= 4) {
    hd.evlr_start = Get<uint64_t>(h + 235);
    hd.evlr_count = Get<uint32_t>(h + 243);
    const uint64_t count64 = Get<uint64_t>(h + 247);
    if (count64 != 0 || legacy_count == 0) hd.point_count = count64;
    for (int i = 0; i < 15; ++i) hd.points_by_return[i] = Get<uint64_t>(h + 255 + 8 * i);
  }
  for (int i = 0; i < 3; ++i) {
    // Every int32 record times the scale plus the offset must be a finite coordinate.
    if (!(hd.scale[i] > 0) || !std::isfinite(hd.scale[i]) || !std::isfinite(hd.offset[i]) ||
        !std::isfinite(2147483648.0 * hd.scale[i] + std::fabs(hd.offset[i]))) {
      Fail("invalid scale/offset in header (scale " + std::to_string(hd.scale[i]) + ")");
    }
  }
  layout = LayoutOf(hd.point_format);
  if (hd.record_length < layout.min_length) {
    Fail("point record length " + std::to_string(hd.record_length) +
         " is smaller than point format " + std::to_string(hd.point_format) + " needs (" +
         std::to_string(layout.min_length) + " bytes)");
  }
  if (hd.offset_to_points > file_size) {
    Fail("point data offset " + std::to_string(hd.offset_to_points) +
         " is past the end of the file (" + std::to_string(file_size) + " bytes)");
  }
  if (hd.offset_to_points < hd.header_size) {
    Fail("point data offset " + std::to_string(hd.offset_to_points) + " lies inside the header (" +
         std::to_string(hd.header_size) + " bytes)");
  }

  // VLRs sit between the header and the point data.
  uint64_t pos = hd.header_size;
  for (uint32_t i = 0; i < hd.vlr_count; ++i) {
    if (pos + kVlrHeaderSize > hd.offset_to_points) {
      Fail("VLR " + std::to_string(i + 1) + " of " + std::to_string(hd.vlr_count) +
           " runs past the start of the point data");
    }
    uint8_t vh[kVlrHeaderSize];
    source->Read(pos, vh, sizeof(vh));
    LasVlr v;
    v.user_id = FixedString(vh + 2, 16);
    v.record_id = Get<uint16_t>(vh + 18);
    const uint16_t length = Get<uint16_t>(vh + 20);
    v.description = FixedString(vh + 22, 32);
    pos += kVlrHeaderSize;
    if (pos + length > hd.offset_to_points) {
      Fail("VLR " + std::to_string(i + 1) + " (" + v.user_id + "/" + std::to_string(v.record_id) +
           ") runs past the start of the point data");
    }
    v.data.resize(length);
    if (length) source->Read(pos, v.data.data(), length);
    pos += length;
    meta.vlrs.push_back(std::move(v));
  }

  const uint64_t point_bytes_available =
      (hd.evlr_count && hd.evlr_start >= hd.offset_to_points && hd.evlr_start <= file_size
           ? hd.evlr_start
           : file_size) -
      hd.offset_to_points;
  if (!compressed && hd.point_count > point_bytes_available / hd.record_length) {
    Fail("the header promises " + std::to_string(hd.point_count) + " points (" +
         std::to_string(hd.point_count) + " x " + std::to_string(hd.record_length) +
         " bytes) but the file holds only " + std::to_string(point_bytes_available) +
         " bytes of point data");
  }

  if (hd.evlr_count) {
    pos = hd.evlr_start;
    const uint64_t points_end =
        hd.offset_to_points + (compressed ? 0 : hd.point_count * hd.record_length);
    if (pos < points_end || pos > file_size) {
      Fail("EVLR offset " + std::to_string(pos) + " is outside the file's free space");
    }
    for (uint32_t i = 0; i < hd.evlr_count; ++i) {
      if (pos + kEvlrHeaderSize > file_size) {
        Fail("EVLR " + std::to_string(i + 1) + " runs past the end of the file");
      }
      uint8_t vh[kEvlrHeaderSize];
      source->Read(pos, vh, sizeof(vh));
      LasVlr v;
      v.extended = true;
      v.user_id = FixedString(vh + 2, 16);
      v.record_id = Get<uint16_t>(vh + 18);
      const uint64_t length = Get<uint64_t>(vh + 20);
      v.description = FixedString(vh + 28, 32);
      pos += kEvlrHeaderSize;
      if (length > file_size - pos) {
        Fail("EVLR " + std::to_string(i + 1) + " runs past the end of the file");
      }
      v.data.resize(length);
      if (length) source->Read(pos, v.data.data(), length);
      pos += length;
      meta.vlrs.push_back(std::move(v));
    }
  }
  if (compressed) ParseLaz();
  crs = CrsFromVlrs(meta.vlrs, options.resolve_crs);
}

void LasReader::Impl::ParseLaz() {
  const LasHeader& hd = meta.header;
  const LasVlr* vlr = nullptr;
  for (const auto& v : meta.vlrs) {
    if (v.user_id == "laszip encoded" && v.record_id == 22204) vlr = &v;
  }
  if (!vlr) Fail("the header marks the points LAZ-compressed but there is no LASzip VLR");
  try {
    laz = laz::ParseLaszipVlr(vlr->data);
  } catch (const std::runtime_error& e) {
    Fail(std::string(e.what()) + ". " + LazAdvice());
  }
  // The item list must describe exactly this point format's records.
  const std::vector<laz::Item> expected =
      laz::ItemsFor(hd.point_format, hd.record_length - layout.min_length);
  bool same = expected.size() == laz.items.size();
  for (std::size_t i = 0; same && i < expected.size(); ++i) {
    same = expected[i].type == laz.items[i].type && expected[i].size == laz.items[i].size;
  }
  if (!same) {
    Fail("the LASzip item list does not describe point format " + std::to_string(hd.point_format) +
         " records of " + std::to_string(hd.record_length) + " bytes");
  }
  const uint64_t file_size = source->size();
  if (hd.point_count == 0) return;
  if (hd.offset_to_points + 8 > file_size)
    Fail("LAZ point data ends before its chunk table offset");
  uint8_t word[8];
  source->Read(hd.offset_to_points, word, 8);
  int64_t table = detail::Get<int64_t>(word);
  if (table == -1) {  // written to a stream: the offset is the file's last 8 bytes
    source->Read(file_size - 8, word, 8);
    table = detail::Get<int64_t>(word);
  }
  const uint64_t first_chunk = hd.offset_to_points + 8;
  if (table == static_cast<int64_t>(hd.offset_to_points)) {
    Fail("the LAZ file has no chunk table (its writer was interrupted)");
  }
  if (table < static_cast<int64_t>(first_chunk) || static_cast<uint64_t>(table) + 8 > file_size) {
    Fail("the LAZ chunk table offset " + std::to_string(table) + " lies outside the point data (" +
         std::to_string(first_chunk) + "-" + std::to_string(file_size) + ")");
  }
  const uint64_t table_end =
      hd.evlr_count && hd.evlr_start > static_cast<uint64_t>(table) && hd.evlr_start <= file_size
          ? hd.evlr_start
          : file_size;
  std::vector<uint8_t> bytes(table_end - static_cast<uint64_t>(table));
  source->Read(static_cast<uint64_t>(table), bytes.data(), bytes.size());
  try {
    chunks = laz::ParseChunkTable(bytes.data(), bytes.size(), first_chunk,
                                  static_cast<uint64_t>(table), laz.chunk_size, hd.point_count);
  } catch (const std::runtime_error& e) {
    Fail(std::string("LAZ chunk table at byte ") + std::to_string(table) + ": " + e.what());
  }
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    // A chunk stores its first record raw, and no coder packs points tighter than this.
    if (chunks[i].bytes < hd.record_length ||
        chunks[i].points > chunks[i].bytes * laz::kMaxPointsPerByte) {
      Fail("LAZ chunk " + std::to_string(i + 1) + " claims " + std::to_string(chunks[i].points) +
           " points in " + std::to_string(chunks[i].bytes) + " bytes");
    }
    if (chunks[i].points * hd.record_length > laz::kMaxChunkBytes) {
      Fail("LAZ chunk " + std::to_string(i + 1) + " holds " + std::to_string(chunks[i].points) +
           " points; lprnet decodes chunks of up to " +
           std::to_string(laz::kMaxChunkBytes / hd.record_length) + " points of this format");
    }
  }
}

void LasReader::Impl::DecodeBatch() {
  // A corrupt chunk stops the reader for good: reading on would hand out later records as if
  // they followed.
  if (!broken.empty()) throw IoError(broken);
  if (!ahead.valid()) Launch();
  try {
    staged = ahead.get();  // rethrows a corrupt chunk's IoError
  } catch (const IoError& e) {
    broken = e.what();
    throw;
  }
  staged_at = 0;
  if (ahead_end < chunks.size()) Launch();
}

void LasReader::Impl::Launch() {
  // One chunk a thread, and no more decoded bytes in flight than one largest chunk holds.
  const std::size_t first = ahead_end;
  const uint64_t rl = meta.header.record_length;
  std::size_t end = first;
  for (uint64_t bytes = 0; end < chunks.size() && end - first < laz::DefaultThreads(); ++end) {
    bytes += chunks[end].points * rl;
    if (end > first && bytes > laz::kMaxChunkBytes) break;
  }
  if (first == end) Fail("LAZ data ends before the header's point count");
  ahead_end = end;
  ahead = std::async(std::launch::async, [this, first, end] { return DecodeChunks(first, end); });
}

std::vector<uint8_t> LasReader::Impl::DecodeChunks(std::size_t first, std::size_t end) const {
  const std::size_t rl = meta.header.record_length;
  const std::size_t count = end - first;
  std::vector<std::vector<uint8_t>> packed(count);
  std::vector<std::size_t> at(count + 1, 0);
  for (std::size_t i = 0; i < count; ++i) {
    const laz::Chunk& c = chunks[first + i];
    packed[i].resize(c.bytes);
    source->Read(c.offset, packed[i].data(), c.bytes);
    at[i + 1] = at[i] + c.points * rl;
  }
  std::vector<uint8_t> records(at[count]);
  cloud::ParallelFor(count, laz::DefaultThreads(), [&](std::size_t i) {
    const std::size_t k = first + i;
    const laz::Chunk& c = chunks[k];
    try {
      laz::DecodeChunk(laz.items, packed[i].data(), packed[i].size(), c.points,
                       records.data() + at[i], rl);
    } catch (const std::runtime_error& e) {
      Fail("LAZ chunk " + std::to_string(k + 1) + " of " + std::to_string(chunks.size()) +
           " (points " + std::to_string(c.first) + "-" + std::to_string(c.first + c.points - 1) +
           ", " + std::to_string(c.bytes) + " bytes at byte offset " + std::to_string(c.offset) +
           ") is corrupt: " + e.what());
    }
  });
  return records;
}

void LasReader::Impl::ReadRecords(std::size_t n, uint8_t* dst) {
  const std::size_t rl = meta.header.record_length;
  if (!compressed) {
    source->Read(meta.header.offset_to_points + next * rl, dst, n * rl);
    return;
  }
  std::size_t want = n * rl;
  while (want) {
    if (staged_at == staged.size()) DecodeBatch();
    const std::size_t take = std::min(want, staged.size() - staged_at);
    std::memcpy(dst, staged.data() + staged_at, take);
    staged_at += take;
    dst += take;
    want -= take;
  }
}

uint32_t LasReader::Impl::AttributeSet() const { return options.attributes ? FileAttributes() : 0; }

uint32_t LasReader::Impl::FileAttributes() const {
  uint32_t bits = cloud::kAttrIntensity | cloud::kAttrReturnNumber | cloud::kAttrNumberOfReturns |
                  cloud::kAttrClassification | cloud::kAttrFlags | cloud::kAttrScanAngle |
                  cloud::kAttrUserData | cloud::kAttrPointSourceId;
  if (layout.gps >= 0) bits |= cloud::kAttrGpsTime;
  if (layout.rgb >= 0) bits |= cloud::kAttrRgb;
  if (layout.nir >= 0) bits |= cloud::kAttrNir;
  if (layout.wave >= 0) bits |= cloud::kAttrWaveform;
  if (meta.header.record_length > layout.min_length) bits |= cloud::kAttrExtraBytes;
  return bits;
}

std::size_t LasReader::Impl::Decode(cloud::PointCloud& out, std::size_t at,
                                    std::size_t max_points) {
  const LasHeader& hd = meta.header;
  std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(max_points, hd.point_count - next));
  const std::size_t rl = hd.record_length;
  const uint8_t* b = nullptr;
  if (compressed && n) {
    // Straight from the decoded batch: up to its end (the caller asks again for the rest).
    if (staged_at == staged.size()) DecodeBatch();
    n = std::min(n, (staged.size() - staged_at) / rl);
    b = staged.data() + staged_at;
    staged_at += n * rl;
  } else {
    buffer.resize(n * rl);
    if (n) ReadRecords(n, buffer.data());
    b = buffer.data();
  }
  next += n;

  const double sx = hd.scale[0], sy = hd.scale[1], sz = hd.scale[2];
  const double ox = hd.offset[0], oy = hd.offset[1], oz = hd.offset[2];
  Eigen::Vector3d* xyz = out.xyz.data() + at;
  for (std::size_t i = 0; i < n; ++i) {
    const uint8_t* p = b + i * rl;
    xyz[i] = Eigen::Vector3d(Get<int32_t>(p) * sx + ox, Get<int32_t>(p + 4) * sy + oy,
                             Get<int32_t>(p + 8) * sz + oz);
  }
  if (!options.attributes) return n;

  // Attributes column by column: simple loops the compiler keeps tight.
  uint16_t* intensity = out.intensity.data() + at;
  uint8_t* ret = out.return_number.data() + at;
  uint8_t* nret = out.number_of_returns.data() + at;
  uint8_t* cls = out.classification.data() + at;
  uint8_t* flags = out.flags.data() + at;
  float* angle = out.scan_angle_deg.data() + at;
  uint8_t* user = out.user_data.data() + at;
  uint16_t* psid = out.point_source_id.data() + at;
  for (std::size_t i = 0; i < n; ++i) intensity[i] = Get<uint16_t>(b + i * rl + 12);
  if (layout.extended) {
    for (std::size_t i = 0; i < n; ++i) {
      const uint8_t* p = b + i * rl;
      ret[i] = p[14] & 0x0F;
      nret[i] = p[14] >> 4;
      flags[i] = p[15];
      cls[i] = p[16];
      user[i] = p[17];
      angle[i] = static_cast<float>(Get<int16_t>(p + 18) * 0.006);
      psid[i] = Get<uint16_t>(p + 20);
    }
  } else {
    for (std::size_t i = 0; i < n; ++i) {
      const uint8_t* p = b + i * rl;
      ret[i] = p[14] & 0x07;
      nret[i] = (p[14] >> 3) & 0x07;
      flags[i] = static_cast<uint8_t>((p[15] >> 5) | (p[14] & 0xC0));
      cls[i] = p[15] & 0x1F;
      angle[i] = static_cast<int8_t>(p[16]);
      user[i] = p[17];
      psid[i] = Get<uint16_t>(p + 18);
    }
  }
  auto column = [&](auto* dst, int offset, std::size_t bytes) {
    if (offset < 0) return;
    for (std::size_t i = 0; i < n; ++i) std::memcpy(dst + i * bytes, b + i * rl + offset, bytes);
  };
  column(reinterpret_cast<uint8_t*>(out.gps_time.data() + at), layout.gps, 8);
  column(reinterpret_cast<uint8_t*>(out.rgb.data() + at), layout.rgb, 6);
  column(reinterpret_cast<uint8_t*>(out.nir.data() + at), layout.nir, 2);
  column(out.waveform.data() + at * cloud::kWaveformBytes, layout.wave, cloud::kWaveformBytes);
  const std::size_t extra = rl - layout.min_length;
  column(out.extra_bytes.data() + at * extra, extra ? static_cast<int>(layout.min_length) : -1,
         extra);
  return n;
}

std::size_t LasReader::Impl::ReadChunk(cloud::PointCloud& out, std::size_t max_points) {
  const std::size_t n =
      static_cast<std::size_t>(std::min<uint64_t>(max_points, meta.header.point_count - next));
  if (out.size() != n || out.Attributes() != AttributeSet()) {
    out.Allocate(n, AttributeSet(), meta.header.record_length - layout.min_length);
  }
  out.crs = crs;
  for (std::size_t done = 0; done < n;) done += Decode(out, done, n - done);
  return n;
}

LasReader::LasReader(const std::string& path, const LasReadOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->name = path;
  impl_->options = options;
  impl_->source = std::make_unique<FileSource>(path);
  impl_->Parse();
}

LasReader::LasReader(const uint8_t* data, std::size_t size, const LasReadOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->name = "<memory>";
  impl_->options = options;
  impl_->source = std::make_unique<MemorySource>(data, size);
  impl_->Parse();
}

LasReader::~LasReader() = default;

const LasMetadata& LasReader::metadata() const { return impl_->meta; }
const cloud::Crs& LasReader::crs() const { return impl_->crs; }
uint32_t LasReader::attributes() const { return impl_->FileAttributes(); }
uint64_t LasReader::remaining() const { return impl_->meta.header.point_count - impl_->next; }
bool LasReader::compressed() const { return impl_->compressed; }

std::size_t LasReader::ReadRecords(std::vector<uint8_t>& out, std::size_t max_points) {
  Impl& m = *impl_;
  const auto n = static_cast<std::size_t>(std::min<uint64_t>(max_points, remaining()));
  out.resize(n * m.meta.header.record_length);
  if (n) m.ReadRecords(n, out.data());
  m.next += n;
  return n;
}

std::size_t LasReader::ReadChunk(cloud::PointCloud& out, std::size_t max_points) {
  return impl_->ReadChunk(out, max_points);
}

cloud::PointCloud ReadLas(const std::string& path, LasMetadata* metadata,
                          const LasReadOptions& options) {
  LasReader reader(path, options);
  const uint64_t total = reader.remaining();
  if (total > std::numeric_limits<std::size_t>::max() / sizeof(Eigen::Vector3d)) {
    throw IoError("'" + path + "': too many points for this machine");
  }
  // Decoded straight into the final arrays: no intermediate copy of the points.
  cloud::PointCloud result;
  LasReader::Impl& impl = *reader.impl_;
  result.Allocate(static_cast<std::size_t>(total), impl.AttributeSet(),
                  impl.meta.header.record_length - impl.layout.min_length);
  for (std::size_t done = 0; done < total;) {
    done += impl.Decode(result, done, options.chunk_points);
  }
  result.crs = reader.crs();
  if (metadata) *metadata = reader.metadata();
  return result;
}

int LasMinVersionMinor(int pf) { return pf >= 6 ? 4 : pf >= 4 ? 3 : pf >= 2 ? 2 : 0; }

namespace {
// Why point format pf cannot hold the cloud, or "" when it can.
std::string WhyFormatCannotStore(int pf, const cloud::PointCloud& c) {
  if (pf < 0 || pf > 10) return "point format " + std::to_string(pf) + " does not exist (0-10)";
  const Layout layout = LayoutOf(pf);
  auto missing = [&](bool ok, const char* what) {
    return ok ? std::string() : "point format " + std::to_string(pf) + " cannot store " + what;
  };
  std::string why;
  if (why.empty()) why = missing(c.gps_time.empty() || layout.gps >= 0, "GPS time");
  if (why.empty()) why = missing(c.rgb.empty() || layout.rgb >= 0, "RGB");
  if (why.empty()) why = missing(c.nir.empty() || layout.nir >= 0, "NIR");
  if (why.empty()) why = missing(c.waveform.empty() || layout.wave >= 0, "wave packets");
  if (!why.empty() || layout.extended) return why;
  for (uint8_t r : c.return_number)
    if (r > 7) return missing(false, "return numbers above 7");
  for (uint8_t r : c.number_of_returns)
    if (r > 7) return missing(false, "return counts above 7");
  for (uint8_t k : c.classification)
    if (k > 31) return missing(false, "classes above 31");
  for (uint8_t f : c.flags) {
    if (f & (cloud::kOverlap | cloud::kScannerChannelMask)) {
      return missing(false, "overlap or scanner-channel flags");
    }
  }
  return "";
}
}  // namespace

bool LasFormatCanStore(int pf, const cloud::PointCloud& c) {
  return WhyFormatCannotStore(pf, c).empty();
}

int LasChoosePointFormat(const cloud::PointCloud& c) {
  // Formats in order of record length: the first that stores everything is the smallest.
  for (int pf : {0, 2, 1, 6, 3, 7, 8, 4, 9, 5, 10}) {
    if (WhyFormatCannotStore(pf, c).empty()) return pf;
  }
  return 10;  // unreachable: format 10 stores every attribute PointCloud has
}

bool LasFits(const cloud::PointCloud& c, const std::array<double, 3>& scale,
             const std::array<double, 3>& offset) {
  const cloud::Bounds b = c.ComputeBounds();
  if (b.Empty()) return true;
  for (int k = 0; k < 3; ++k) {
    const double lo = std::round((b.min[k] - offset[k]) / scale[k]);
    const double hi = std::round((b.max[k] - offset[k]) / scale[k]);
    if (!(lo >= std::numeric_limits<int32_t>::min() && hi <= std::numeric_limits<int32_t>::max())) {
      return false;
    }
  }
  return true;
}

void WriteLas(const std::string& path, const cloud::PointCloud& c, const LasWriteOptions& opt) {
  c.CheckConsistent();
  auto fail = [&](const std::string& why) { throw IoError("cannot write '" + path + "': " + why); };
  const int pf = opt.point_format >= 0 ? opt.point_format : LasChoosePointFormat(c);
  if (const std::string why = WhyFormatCannotStore(pf, c); !why.empty()) fail(why);
  const Layout layout = LayoutOf(pf);
  const uint64_t count = c.size();
  int minor = opt.version_minor;
  if (minor < 0) {
    minor = (pf <= 5 && count <= std::numeric_limits<uint32_t>::max())
                ? std::max(2, LasMinVersionMinor(pf))
                : 4;
  }
  if (minor > 4) fail("LAS 1." + std::to_string(minor) + " does not exist");
  if (minor < LasMinVersionMinor(pf)) {
    fail("point format " + std::to_string(pf) + " needs LAS 1." +
         std::to_string(LasMinVersionMinor(pf)) + " or later");
  }
  if (minor < 4 && count > std::numeric_limits<uint32_t>::max()) {
    fail("more than 2^32-1 points need LAS 1.4");
  }
  const std::size_t extra = c.extra_bytes_stride;
  const std::size_t rl = layout.min_length + extra;
  if (rl > 65535) fail("point record too long");

  // Quantise: the bounds are those of the stored integers, so the header matches the points.
  cloud::Bounds bounds = c.ComputeBounds();
  std::array<double, 3> offset = opt.offset;
  if (opt.auto_offset) {
    for (int k = 0; k < 3; ++k) {
      offset[k] = bounds.Empty() ? 0.0 : std::round((bounds.min[k] + bounds.max[k]) / 2.0);
    }
  }
  for (int k = 0; k < 3; ++k) {
    if (!(opt.scale[k] > 0)) fail("scale must be positive");
    if (!bounds.Empty()) {
      const double lo = (bounds.min[k] - offset[k]) / opt.scale[k];
      const double hi = (bounds.max[k] - offset[k]) / opt.scale[k];
      if (!(lo >= std::numeric_limits<int32_t>::min() &&
            hi <= std::numeric_limits<int32_t>::max())) {
        fail("coordinates do not fit 32-bit integers at scale " + std::to_string(opt.scale[k]) +
             " (choose a coarser scale or another offset)");
      }
    }
  }

  // Records: carried VLRs minus anything describing CRS or compression, plus our CRS records.
  std::vector<LasVlr> vlrs;
  for (const auto& v : opt.vlrs) {
    const bool crs_record =
        (v.user_id == "LASF_Projection") || (v.user_id == "liblas" && v.record_id == 2112);
    if (crs_record || v.user_id == "laszip encoded") continue;
    vlrs.push_back(v);
  }
  uint16_t global_encoding = opt.global_encoding & ~uint16_t{0x10};
  if (!c.crs.Empty()) {
    const bool wkt_only = pf >= 6 || (minor >= 4 && c.crs.epsg == 0);
    std::vector<uint16_t> keys = wkt_only ? std::vector<uint16_t>{} : GeoKeysFromCrs(c.crs);
    if (!keys.empty()) {
      LasVlr v{"LASF_Projection", 34735, "GeoKeyDirectoryTag", {}, false};
      v.data.resize(keys.size() * 2);
      std::memcpy(v.data.data(), keys.data(), v.data.size());
      vlrs.push_back(std::move(v));
    }
    const std::string wkt =
        (wkt_only || keys.empty() || !c.crs.wkt.empty()) ? CrsToWkt1(c.crs) : "";
    if (!wkt.empty()) {
      LasVlr v{"LASF_Projection",
               2112,
               "OGC COORDINATE SYSTEM WKT",
               {},
               minor >= 4 && wkt.size() > 65535};
      v.data.assign(wkt.begin(), wkt.end());
      v.data.push_back(0);
      vlrs.push_back(std::move(v));
      if (minor >= 4) global_encoding |= 0x10;
    }
  }
  if (opt.compress) {
    vlrs.push_back({"laszip encoded", 22204, "lprnet LAZ (LASzip 3.4 compatible)",
                    laz::LaszipVlrData(pf, extra, opt.laz_chunk_size), false});
  }
  std::vector<const LasVlr*> regular, extended;
  for (const auto& v : vlrs) {
    const bool ext = v.extended || v.data.size() > 65535;
    if (ext && minor < 4)
      fail("record " + v.user_id + "/" + std::to_string(v.record_id) + " needs LAS 1.4");
    (ext ? extended : regular).push_back(&v);
  }

  const uint16_t header_size = minor >= 4 ? 375 : minor == 3 ? 235 : 227;
  uint64_t offset_to_points = header_size;
  for (const LasVlr* v : regular) offset_to_points += kVlrHeaderSize + v->data.size();
  if (offset_to_points > std::numeric_limits<uint32_t>::max()) fail("VLRs too large");

  detail::AtomicFile out(path);
  std::vector<uint8_t> header(offset_to_points, 0);
  uint8_t* p = header.data() + header_size;
  for (const LasVlr* v : regular) {
    PutFixedString(p + 2, 16, v->user_id);
    Put<uint16_t>(p + 18, v->record_id);
    Put<uint16_t>(p + 20, static_cast<uint16_t>(v->data.size()));
    PutFixedString(p + 22, 32, v->description);
    if (!v->data.empty()) std::memcpy(p + kVlrHeaderSize, v->data.data(), v->data.size());
    p += kVlrHeaderSize + v->data.size();
  }
  out.Write(header.data(), header.size());  // the header block itself is patched at the end

  std::array<uint64_t, 15> by_return{};
  std::array<int32_t, 3> qmin{std::numeric_limits<int32_t>::max(),
                              std::numeric_limits<int32_t>::max(),
                              std::numeric_limits<int32_t>::max()};
  std::array<int32_t, 3> qmax{std::numeric_limits<int32_t>::min(),
                              std::numeric_limits<int32_t>::min(),
                              std::numeric_limits<int32_t>::min()};
  // Fills n records from point `start` into r0 and gathers the header's statistics.
  auto fill = [&](std::size_t start, std::size_t n, uint8_t* r0) {
    std::memset(r0, 0, n * rl);
    for (std::size_t j = 0; j < n; ++j) {
      const std::size_t i = start + j;
      uint8_t* r = r0 + j * rl;
      for (int k = 0; k < 3; ++k) {
        const auto q = static_cast<int32_t>(std::llround((c.xyz[i][k] - offset[k]) / opt.scale[k]));
        qmin[k] = std::min(qmin[k], q);
        qmax[k] = std::max(qmax[k], q);
        Put<int32_t>(r + 4 * k, q);
      }
      if (!c.intensity.empty()) Put<uint16_t>(r + 12, c.intensity[i]);
      const uint8_t ret = c.return_number.empty() ? 0 : c.return_number[i];
      const uint8_t nret = c.number_of_returns.empty() ? 0 : c.number_of_returns[i];
      const uint8_t flags = c.flags.empty() ? 0 : c.flags[i];
      const uint8_t cls = c.classification.empty() ? 0 : c.classification[i];
      const float angle = c.scan_angle_deg.empty() ? 0.f : c.scan_angle_deg[i];
      if (ret >= 1 && ret <= 15) ++by_return[ret - 1];  // legacy fields take the first five
      if (layout.extended) {
        r[14] = static_cast<uint8_t>((ret & 0x0F) | (nret << 4));
        r[15] = flags;
        r[16] = cls;
        r[17] = c.user_data.empty() ? 0 : c.user_data[i];
        const double a = std::clamp(std::round(angle / 0.006), -32768.0, 32767.0);
        Put<int16_t>(r + 18, static_cast<int16_t>(a));
        Put<uint16_t>(r + 20, c.point_source_id.empty() ? 0 : c.point_source_id[i]);
      } else {
        r[14] = static_cast<uint8_t>((ret & 0x07) | ((nret & 0x07) << 3) | (flags & 0xC0));
        r[15] = static_cast<uint8_t>((cls & 0x1F) | ((flags & 0x07) << 5));
        r[16] =
            static_cast<uint8_t>(static_cast<int8_t>(std::clamp(std::round(angle), -128.f, 127.f)));
        r[17] = c.user_data.empty() ? 0 : c.user_data[i];
        Put<uint16_t>(r + 18, c.point_source_id.empty() ? 0 : c.point_source_id[i]);
      }
      if (layout.gps >= 0) Put<double>(r + layout.gps, c.gps_time.empty() ? 0.0 : c.gps_time[i]);
      if (layout.rgb >= 0 && !c.rgb.empty()) std::memcpy(r + layout.rgb, c.rgb[i].data(), 6);
      if (layout.nir >= 0 && !c.nir.empty()) Put<uint16_t>(r + layout.nir, c.nir[i]);
      if (layout.wave >= 0 && !c.waveform.empty()) {
        std::memcpy(r + layout.wave, &c.waveform[i * cloud::kWaveformBytes], cloud::kWaveformBytes);
      }
      if (extra) std::memcpy(r + layout.min_length, &c.extra_bytes[i * extra], extra);
    }
  };

  uint64_t evlr_start = offset_to_points + count * rl;
  if (!opt.compress) {
    constexpr std::size_t kChunk = 1u << 16;
    std::vector<uint8_t> buf;
    for (std::size_t start = 0; start < count; start += kChunk) {
      const std::size_t n = std::min<std::size_t>(kChunk, count - start);
      buf.resize(n * rl);
      fill(start, n, buf.data());
      out.Write(buf.data(), buf.size());
    }
  } else {
    // LAZ: an 8-byte pointer to the chunk table, the chunks (encoded a batch at a time on all
    // cores, written in order), then the table.
    const std::vector<laz::Item> items = laz::ItemsFor(pf, extra);
    const std::size_t per_chunk = std::max<uint32_t>(1, opt.laz_chunk_size);
    const unsigned threads = laz::DefaultThreads();
    uint8_t word[8] = {};
    out.Write(word, 8);
    std::vector<laz::Chunk> chunks;
    uint64_t at = offset_to_points + 8;
    std::vector<std::vector<uint8_t>> records(threads), packed(threads);
    for (std::size_t start = 0; start < count;) {
      std::vector<std::size_t> first, size;
      for (unsigned t = 0; t < threads && start < count; ++t) {
        const std::size_t n = std::min<std::size_t>(per_chunk, count - start);
        records[t].resize(n * rl);
        fill(start, n, records[t].data());
        first.push_back(start);
        size.push_back(n);
        start += n;
      }
      cloud::ParallelFor(first.size(), threads, [&](std::size_t t) {
        packed[t].clear();
        laz::EncodeChunk(items, records[t].data(), size[t], rl, packed[t]);
      });
      for (std::size_t t = 0; t < first.size(); ++t) {
        out.Write(packed[t].data(), packed[t].size());
        chunks.push_back({at, packed[t].size(), first[t], size[t]});
        at += packed[t].size();
      }
    }
    Put<int64_t>(word, static_cast<int64_t>(at));
    out.WriteAt(offset_to_points, word, 8);
    const std::vector<uint8_t> table = laz::ChunkTableBytes(chunks, false);
    out.Write(table.data(), table.size());
    evlr_start = at + table.size();
  }

  for (const LasVlr* v : extended) {
    uint8_t vh[kEvlrHeaderSize] = {};
    PutFixedString(vh + 2, 16, v->user_id);
    Put<uint16_t>(vh + 18, v->record_id);
    Put<uint64_t>(vh + 20, v->data.size());
    PutFixedString(vh + 28, 32, v->description);
    out.Write(vh, sizeof(vh));
    out.Write(v->data.data(), v->data.size());
  }

  uint8_t* h = header.data();
  std::memcpy(h, "LASF", 4);
  Put<uint16_t>(h + 4, opt.file_source_id);
  if (minor > 0) Put<uint16_t>(h + 6, global_encoding);
  h[24] = 1;
  h[25] = static_cast<uint8_t>(minor);
  PutFixedString(h + 26, 32, "lprnet");
  PutFixedString(h + 58, 32, opt.software);
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  Put<uint16_t>(h + 90, static_cast<uint16_t>(tm.tm_yday + 1));
  Put<uint16_t>(h + 92, static_cast<uint16_t>(tm.tm_year + 1900));
  Put<uint16_t>(h + 94, header_size);
  Put<uint32_t>(h + 96, static_cast<uint32_t>(offset_to_points));
  Put<uint32_t>(h + 100, static_cast<uint32_t>(regular.size()));
  h[104] = static_cast<uint8_t>(pf | (opt.compress ? 0x80 : 0));
  Put<uint16_t>(h + 105, static_cast<uint16_t>(rl));
  // Legacy counts stay zero for formats 6-10 and for counts that do not fit, as 1.4 requires.
  const bool legacy_counts = pf <= 5 && count <= std::numeric_limits<uint32_t>::max();
  if (legacy_counts) {
    Put<uint32_t>(h + 107, static_cast<uint32_t>(count));
    for (int i = 0; i < 5; ++i) Put<uint32_t>(h + 111 + 4 * i, static_cast<uint32_t>(by_return[i]));
  }
  for (int k = 0; k < 3; ++k) {
    Put<double>(h + 131 + 8 * k, opt.scale[k]);
    Put<double>(h + 155 + 8 * k, offset[k]);
    const double mx = count ? qmax[k] * opt.scale[k] + offset[k] : 0.0;
    const double mn = count ? qmin[k] * opt.scale[k] + offset[k] : 0.0;
    Put<double>(h + 179 + 16 * k, mx);
    Put<double>(h + 187 + 16 * k, mn);
  }
  if (minor >= 4) {
    Put<uint64_t>(h + 235, extended.empty() ? 0 : evlr_start);
    Put<uint32_t>(h + 243, static_cast<uint32_t>(extended.size()));
    Put<uint64_t>(h + 247, count);
    for (int i = 0; i < 15; ++i) Put<uint64_t>(h + 255 + 8 * i, by_return[i]);
  }
  out.WriteAt(0, h, header_size);
  out.Commit();
}

}  // namespace lprnet::io
