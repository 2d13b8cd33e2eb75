// PCD through PCL's reader/writer; part of the lprnet-pcl module (common/modules.h).
#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string_view>

#include "../modules/pcl_impl.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

namespace lprnet::io {
namespace {

const pcl::PCLPointField* Field(const pcl::PCLPointCloud2& c, const std::string& name) {
  for (const auto& f : c.fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

double ReadField(const uint8_t* p, uint8_t type) {
  switch (type) {
    case pcl::PCLPointField::INT8:
      return *reinterpret_cast<const int8_t*>(p);
    case pcl::PCLPointField::UINT8:
      return *p;
    case pcl::PCLPointField::INT16: {
      int16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case pcl::PCLPointField::UINT16: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case pcl::PCLPointField::INT32: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case pcl::PCLPointField::UINT32: {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case pcl::PCLPointField::FLOAT32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case pcl::PCLPointField::FLOAT64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
    default:
      return std::nan("");
  }
}

// An attribute in the target type's range; NaN (a float field of any bits) becomes 0.
template <typename T>
T Clamped(double v) {
  if (!(v > 0)) return 0;
  return static_cast<T>(std::min(v, static_cast<double>(std::numeric_limits<T>::max())));
}

std::size_t FieldSize(uint8_t type) {
  switch (type) {
    case pcl::PCLPointField::INT8:
    case pcl::PCLPointField::UINT8:
      return 1;
    case pcl::PCLPointField::INT16:
    case pcl::PCLPointField::UINT16:
      return 2;
    case pcl::PCLPointField::FLOAT64:
      return 8;
    default:
      return 4;
  }
}

// PCL's reader crashes on some malformed headers and allocates whatever a header declares, so
// the header is checked here first: every required line present once, consistent field lists,
// and a body that can hold what the header declares (fuzzing found a 300-byte file that made
// PCL allocate 2.3 GB from a compressed block's declared size).
void ValidatePcdHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  auto fail = [&](const std::string& why) {
    throw IoError("'" + path + "': not a readable PCD file (" + why + ")");
  };
  std::string line;
  std::size_t fields = 0, sizes = 0, types = 0, counts = 0, record = 0, values_per_point = 0;
  std::vector<std::size_t> size_list, count_list;
  long long width = -1, height = 1, points = -1;
  std::string data;
  std::set<std::string> seen;
  uint64_t header_bytes = 0;
  for (int lines = 0; std::getline(in, line) && lines < 64; ++lines) {
    header_bytes += line.size() + 1;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key.empty() || key[0] == '#') continue;
    if (!seen.insert(key).second) fail("a second " + key.substr(0, 20) + " line");
    std::vector<std::string> values;
    for (std::string v; ls >> v;) values.push_back(v);
    auto number = [&](const std::string& v) {
      try {
        std::size_t used = 0;
        const long long n = std::stoll(v, &used);
        if (used != v.size() || n < 0 || n > (1LL << 40)) fail("bad number '" + v + "' in " + key);
        return n;
      } catch (const std::logic_error&) {
        fail("bad number '" + v.substr(0, 20) + "' in " + key);
      }
      return 0LL;
    };
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "FIELDS")
      fields = values.size();
    else if (key == "SIZE") {
      sizes = values.size();
      for (auto& v : values) size_list.push_back(number(v));
    } else if (key == "TYPE")
      types = values.size();
    else if (key == "COUNT") {
      counts = values.size();
      for (auto& v : values) count_list.push_back(number(v));
    } else if (key == "WIDTH" && values.size() == 1)
      width = number(values[0]);
    else if (key == "HEIGHT" && values.size() == 1)
      height = number(values[0]);
    else if (key == "POINTS" && values.size() == 1)
      points = number(values[0]);
    else if (key == "DATA" && values.size() == 1) {
      data = values[0];
      break;
    } else
      fail("unexpected header line '" + line.substr(0, 40) + "'");
  }
  if (data.empty()) fail("no DATA line");
  // PCL's header parser does not stop at DATA: it goes on through lines that start with a
  // keyword (by prefix, after skipping empty and comment lines), so body bytes such as
  // "COLUMNS..." redefine the fields under its feet (a use-after-free found by pcd_fuzzer).
  {
    const auto body_at = in.tellg();
    static const char* kKeywords[] = {"VERSION", "FIELDS", "COLUMNS",   "SIZE",   "TYPE", "COUNT",
                                      "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
    for (std::string next; std::getline(in, next);) {
      if (next.empty()) continue;
      const std::size_t start = next.find_first_not_of(" \t\r\f\v");
      if (start == std::string::npos) break;
      const std::string_view text(next.data() + start, next.size() - start);
      if (text.front() == '#') continue;
      for (const char* k : kKeywords) {
        if (text.rfind(k, 0) == 0) fail("data that PCL would read as a header line");
      }
      break;
    }
    in.clear();
    in.seekg(body_at);
  }
  if (fields == 0 || sizes != fields || types != fields || (counts && counts != fields)) {
    fail("FIELDS, SIZE, TYPE and COUNT disagree");
  }
  if (width < 0 || points < 0 || width * height != points)
    fail("WIDTH x HEIGHT differs from POINTS");
  if (data != "ascii" && data != "binary" && data != "binary_compressed")
    fail("unknown DATA '" + data.substr(0, 20) + "'");
  for (std::size_t i = 0; i < fields; ++i) {
    const std::size_t sz = size_list[i], count = counts ? count_list[i] : 1;
    if (sz != 1 && sz != 2 && sz != 4 && sz != 8) fail("field size " + std::to_string(sz));
    if (count < 1 || count > 4096) fail("field count " + std::to_string(count));
    record += sz * count;
    values_per_point += count;
  }
  const uint64_t file_size = std::filesystem::file_size(path);
  const uint64_t body = file_size > header_bytes ? file_size - header_bytes : 0;
  const uint64_t declared = static_cast<uint64_t>(points) * record;
  if (data == "binary" && body < declared) fail("binary data is truncated");
  // Text needs at least a digit and a separator per value.
  if (data == "ascii" && body < static_cast<uint64_t>(points) * values_per_point * 2)
    fail("fewer values than POINTS declares");
  if (data == "binary_compressed") {
    uint32_t sizes_of_block[2] = {0, 0};  // compressed, uncompressed
    in.read(reinterpret_cast<char*>(sizes_of_block), sizeof sizes_of_block);
    if (!in) fail("no compressed block");
    // LZF expands at most ~100x (a 3-byte back reference copies at most 264 bytes).
    if (sizes_of_block[1] != declared || sizes_of_block[0] > body - 8 ||
        declared > 100ULL * sizes_of_block[0] + 64) {
      fail("the compressed block's sizes disagree with the header or the file");
    }
  }
}

}  // namespace

cloud::PointCloud ReadPcdFile(const std::string& path) {
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // errors come back as IoError
  pcl::PCLPointCloud2 pc;
  pcl::PCDReader reader;
  if (!std::filesystem::is_regular_file(path)) throw IoError("cannot open '" + path + "'");
  if (std::filesystem::file_size(path) == 0) throw IoError("'" + path + "': file is empty");
  ValidatePcdHeader(path);
  if (reader.read(path, pc) < 0) throw IoError("'" + path + "': not a readable PCD file");
  const pcl::PCLPointField* fx = Field(pc, "x");
  const pcl::PCLPointField* fy = Field(pc, "y");
  const pcl::PCLPointField* fz = Field(pc, "z");
  if (!fx || !fy || !fz) throw IoError("'" + path + "': PCD has no x, y, z fields");
  const std::size_t n = static_cast<std::size_t>(pc.width) * pc.height;
  if (pc.data.size() < n * pc.point_step) throw IoError("'" + path + "': PCD data is truncated");
  const pcl::PCLPointField* fi = Field(pc, "intensity");
  const pcl::PCLPointField* frgb = Field(pc, "rgb");
  if (!frgb) frgb = Field(pc, "rgba");
  const pcl::PCLPointField* flabel = Field(pc, "label");
  for (const auto* f : {fx, fy, fz, fi, frgb, flabel}) {
    // rgb is read as its 4 packed bytes whatever type the header gives it.
    const std::size_t size = f == frgb ? 4 : f ? FieldSize(f->datatype) : 0;
    if (f && static_cast<uint64_t>(f->offset) + size > pc.point_step) {
      throw IoError("'" + path + "': field '" + f->name + "' lies outside the point record");
    }
  }
  cloud::PointCloud c;
  c.xyz.reserve(n);
  if (fi) c.intensity.reserve(n);
  if (frgb) c.rgb.reserve(n);
  if (flabel) c.classification.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const uint8_t* p = pc.data.data() + i * pc.point_step;
    const Eigen::Vector3d q(ReadField(p + fx->offset, fx->datatype),
                            ReadField(p + fy->offset, fy->datatype),
                            ReadField(p + fz->offset, fz->datatype));
    // Unorganised PCD marks missing points with NaN; they are not points.
    if (!q.allFinite()) continue;
    c.xyz.push_back(q);
    if (fi) c.intensity.push_back(Clamped<uint16_t>(ReadField(p + fi->offset, fi->datatype)));
    if (frgb) {
      uint32_t packed;
      std::memcpy(&packed, p + frgb->offset, 4);
      c.rgb.push_back({static_cast<uint16_t>(((packed >> 16) & 0xFF) * 257),
                       static_cast<uint16_t>(((packed >> 8) & 0xFF) * 257),
                       static_cast<uint16_t>((packed & 0xFF) * 257)});
    }
    if (flabel)
      c.classification.push_back(Clamped<uint8_t>(ReadField(p + flabel->offset, flabel->datatype)));
  }
  return c;
}

void WritePcdFile(const std::string& path, const cloud::PointCloud& c) {
  c.CheckConsistent();
  pcl::PCLPointCloud2 pc;
  uint32_t offset = 0;
  auto add = [&](const char* name, uint8_t type, uint32_t size) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    pc.fields.push_back(f);
    offset += size;
  };
  add("x", pcl::PCLPointField::FLOAT64, 8);
  add("y", pcl::PCLPointField::FLOAT64, 8);
  add("z", pcl::PCLPointField::FLOAT64, 8);
  if (!c.intensity.empty()) add("intensity", pcl::PCLPointField::FLOAT32, 4);
  if (!c.rgb.empty()) add("rgb", pcl::PCLPointField::FLOAT32, 4);  // PCL's packed 8-bit colour
  if (!c.classification.empty()) add("label", pcl::PCLPointField::UINT32, 4);
  pc.point_step = offset;
  pc.width = static_cast<uint32_t>(c.size());
  pc.height = 1;
  pc.is_dense = true;
  pc.row_step = pc.point_step * pc.width;
  pc.data.resize(static_cast<std::size_t>(pc.row_step));
  for (std::size_t i = 0; i < c.size(); ++i) {
    uint8_t* p = pc.data.data() + i * pc.point_step;
    std::memcpy(p, c.xyz[i].data(), 24);
    uint32_t o = 24;
    if (!c.intensity.empty()) {
      const float v = c.intensity[i];
      std::memcpy(p + o, &v, 4);
      o += 4;
    }
    if (!c.rgb.empty()) {
      const uint32_t packed = (uint32_t{c.rgb[i][0]} >> 8) << 16 |
                              (uint32_t{c.rgb[i][1]} >> 8) << 8 | (uint32_t{c.rgb[i][2]} >> 8);
      std::memcpy(p + o, &packed, 4);
      o += 4;
    }
    if (!c.classification.empty()) {
      const uint32_t v = c.classification[i];
      std::memcpy(p + o, &v, 4);
    }
  }
  const std::string temp = path + ".tmp-" + std::to_string(::getpid());
  pcl::PCDWriter writer;
  if (writer.writeBinary(temp, pc) != 0) {
    std::remove(temp.c_str());
    throw IoError("cannot write '" + path + "'");
  }
  std::error_code ec;
  std::filesystem::rename(temp, path, ec);
  if (ec) {
    std::remove(temp.c_str());
    throw IoError("cannot move output into place at '" + path + "': " + ec.message());
  }
}

}  // namespace lprnet::io

namespace lprnet::detail {

cloud::PointCloud ReadPcdWithPcl(const std::string& path) { return io::ReadPcdFile(path); }
void WritePcdWithPcl(const std::string& path, const cloud::PointCloud& cloud) {
  io::WritePcdFile(path, cloud);
}

}  // namespace lprnet::detail
