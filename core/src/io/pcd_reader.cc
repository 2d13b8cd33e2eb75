// PCD (PCL's point cloud format, v0.6 / v0.7): ascii, binary and binary_compressed (LZF),
// read here rather than by PCL: PCL's parser allocates what a header declares, reads body lines
// as header lines and crashed on three kinds of 300-byte files found by pcd_fuzzer. Written
// from the format's description (PCL documentation, "The PCD file format"); PCL stays the
// writer and the oracle (pcl_oracle_test).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

namespace lprnet::io {
namespace {

struct Field {
  std::string name;
  std::size_t size = 4, count = 1, offset = 0;  // offset within a binary record
  char type = 'F';                              // I, U or F
};

struct Header {
  std::vector<Field> fields;
  uint64_t points = 0;
  std::size_t record = 0;  // bytes of one point in binary data
  std::string data;
  uint64_t body_at = 0;  // byte offset of the data
};

[[noreturn]] void Fail(const std::string& path, const std::string& why) {
  throw IoError("'" + path + "': not a readable PCD file (" + why + ")");
}

uint64_t Number(const std::string& path, const std::string& key, const std::string& v) {
  std::size_t used = 0;
  unsigned long long n = 0;
  try {
    n = std::stoull(v, &used);
  } catch (const std::logic_error&) {
    used = 0;
  }
  if (used != v.size() || v.empty() || v[0] == '-' || n > (1ULL << 40))
    Fail(path, "bad number '" + v.substr(0, 20) + "' in " + key);
  return n;
}

Header ReadHeader(std::ifstream& in, const std::string& path) {
  Header h;
  std::vector<std::string> names, sizes, types, counts;
  uint64_t width = 0, height = 1;
  bool have_width = false, have_points = false;
  std::vector<std::string> seen;
  std::string line;
  for (int lines = 0; std::getline(in, line); ++lines) {
    if (lines >= 64) Fail(path, "no DATA line within 64 header lines");
    h.body_at += line.size() + 1;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key.empty() || key[0] == '#') continue;
    if (key == "COLUMNS") key = "FIELDS";  // v0.6
    if (std::find(seen.begin(), seen.end(), key) != seen.end())
      Fail(path, "a second " + key.substr(0, 20) + " line");
    seen.push_back(key);
    std::vector<std::string> values;
    for (std::string v; ls >> v;) values.push_back(v);
    auto one = [&]() -> const std::string& {
      if (values.size() != 1) Fail(path, key + " takes one value");
      return values[0];
    };
    if (key == "VERSION" || key == "VIEWPOINT") {
      continue;
    } else if (key == "FIELDS") {
      names = values;
    } else if (key == "SIZE") {
      sizes = values;
    } else if (key == "TYPE") {
      types = values;
    } else if (key == "COUNT") {
      counts = values;
    } else if (key == "WIDTH") {
      width = Number(path, key, one());
      have_width = true;
    } else if (key == "HEIGHT") {
      height = Number(path, key, one());
    } else if (key == "POINTS") {
      h.points = Number(path, key, one());
      have_points = true;
    } else if (key == "DATA") {
      h.data = one();
      break;
    } else {
      Fail(path, "unexpected header line '" + line.substr(0, 40) + "'");
    }
  }
  if (h.data.empty()) Fail(path, "no DATA line");
  if (h.data != "ascii" && h.data != "binary" && h.data != "binary_compressed")
    Fail(path, "unknown DATA '" + h.data.substr(0, 20) + "'");
  if (names.empty() || sizes.size() != names.size() || types.size() != names.size() ||
      (!counts.empty() && counts.size() != names.size())) {
    Fail(path, "FIELDS, SIZE, TYPE and COUNT disagree");
  }
  // Every count stays far below 2^64 in the products that follow (points x record bytes).
  if (width != 0 && height > (1ULL << 40) / width) Fail(path, "WIDTH x HEIGHT is too large");
  if (!have_points) h.points = width * height;
  if ((have_width && width * height != h.points)) Fail(path, "WIDTH x HEIGHT differs from POINTS");
  for (std::size_t i = 0; i < names.size(); ++i) {
    Field f;
    f.name = names[i];
    f.size = Number(path, "SIZE", sizes[i]);
    f.count = counts.empty() ? 1 : Number(path, "COUNT", counts[i]);
    f.type = types[i].size() == 1 ? types[i][0] : '?';
    if (f.type != 'I' && f.type != 'U' && f.type != 'F')
      Fail(path, "field type '" + types[i].substr(0, 8) + "'");
    const bool size_ok = f.type == 'F' ? (f.size == 4 || f.size == 8)
                                       : (f.size == 1 || f.size == 2 || f.size == 4 || f.size == 8);
    if (!size_ok) Fail(path, "field '" + f.name + "' has size " + std::to_string(f.size));
    if (f.count < 1 || f.count > 4096) Fail(path, "field count " + std::to_string(f.count));
    f.offset = h.record;
    h.record += f.size * f.count;
    h.fields.push_back(f);
    if (h.record > (1u << 20)) Fail(path, "a point record above 1 MiB");
  }
  return h;
}

template <typename T>
double Load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return static_cast<double>(v);
}

// One value of a field (little-endian, as PCD stores it on every platform PCL writes).
double Value(const uint8_t* p, const Field& f) {
  if (f.type == 'F') return f.size == 4 ? Load<float>(p) : Load<double>(p);
  const bool s = f.type == 'I';
  switch (f.size) {
    case 1:
      return s ? Load<int8_t>(p) : Load<uint8_t>(p);
    case 2:
      return s ? Load<int16_t>(p) : Load<uint16_t>(p);
    case 4:
      return s ? Load<int32_t>(p) : Load<uint32_t>(p);
    default:
      return s ? Load<int64_t>(p) : Load<uint64_t>(p);
  }
}

// An attribute in the target type's range; NaN becomes 0.
template <typename T>
T Clamped(double v) {
  if (!(v > 0)) return 0;
  return static_cast<T>(std::min(v, static_cast<double>(std::numeric_limits<T>::max())));
}

// LZF (the format binary_compressed uses): a control byte below 32 starts a literal run of
// c + 1 bytes; otherwise it is a back reference of (c >> 5) + 2 bytes (7: plus the next byte)
// at distance ((c & 31) << 8) + next + 1. Every read and copy is bounds-checked.
bool Lzf(const uint8_t* in, std::size_t in_size, std::vector<uint8_t>& out) {
  std::size_t i = 0, o = 0;
  while (i < in_size) {
    const unsigned c = in[i++];
    if (c < 32) {
      const std::size_t n = c + 1;
      if (i + n > in_size || o + n > out.size()) return false;
      std::memcpy(out.data() + o, in + i, n);
      i += n;
      o += n;
    } else {
      std::size_t n = c >> 5;
      if (n == 7) {
        if (i >= in_size) return false;
        n += in[i++];
      }
      n += 2;
      if (i >= in_size) return false;
      const std::size_t back = ((c & 31u) << 8) + in[i++] + 1;
      if (back > o || o + n > out.size()) return false;
      for (std::size_t k = 0; k < n; ++k, ++o) out[o] = out[o - back];  // may overlap
    }
  }
  return o == out.size();
}

}  // namespace

cloud::PointCloud ReadPcd(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) throw IoError("cannot open '" + path + "'");
  const uint64_t file_size = std::filesystem::file_size(path);
  if (file_size == 0) throw IoError("'" + path + "': file is empty");
  std::ifstream in(path, std::ios::binary);
  const Header h = ReadHeader(in, path);
  auto find = [&](std::initializer_list<const char*> names) -> const Field* {
    for (const char* n : names) {
      for (const auto& f : h.fields)
        if (f.name == n) return &f;
    }
    return nullptr;
  };
  const Field* fx = find({"x"});
  const Field* fy = find({"y"});
  const Field* fz = find({"z"});
  if (!fx || !fy || !fz) Fail(path, "no x, y, z fields");
  const Field* fi = find({"intensity"});
  const Field* frgb = find({"rgb", "rgba"});
  const Field* flabel = find({"label"});
  if (frgb && frgb->size != 4) Fail(path, "field 'rgb' is not 4 bytes");
  const uint64_t body = file_size > h.body_at ? file_size - h.body_at : 0;

  // One record per point, in the binary layout (ascii values are converted into it).
  std::vector<uint8_t> records;
  if (h.data == "binary") {
    if (body / h.record < h.points) Fail(path, "binary data is truncated");
    records.resize(h.points * h.record);
    in.read(reinterpret_cast<char*>(records.data()), static_cast<std::streamsize>(records.size()));
    if (!in) Fail(path, "binary data is truncated");
  } else if (h.data == "binary_compressed") {
    uint32_t sizes[2] = {0, 0};  // compressed, uncompressed
    in.read(reinterpret_cast<char*>(sizes), sizeof sizes);
    if (!in) Fail(path, "no compressed block");
    const uint64_t declared = h.points * h.record;
    // LZF expands at most ~100x (a 3-byte back reference copies at most 264 bytes).
    if (sizes[1] != declared || sizes[0] > body - 8 || declared > 100ULL * sizes[0] + 64)
      Fail(path, "the compressed block's sizes disagree with the header or the file");
    std::vector<uint8_t> packed(sizes[0]), fields(sizes[1]);
    in.read(reinterpret_cast<char*>(packed.data()), sizes[0]);
    if (!in || !Lzf(packed.data(), packed.size(), fields))
      Fail(path, "the compressed block does not unpack");
    // Unpacked, each field's values lie together (structure of arrays).
    records.resize(declared);
    std::size_t at = 0;
    for (const auto& f : h.fields) {
      const std::size_t bytes = f.size * f.count;
      for (uint64_t p = 0; p < h.points; ++p, at += bytes)
        std::memcpy(records.data() + p * h.record + f.offset, fields.data() + at, bytes);
    }
  } else {
    std::size_t values = 0;
    for (const auto& f : h.fields) values += f.count;
    if (body / 2 / values < h.points) Fail(path, "fewer values than POINTS declares");
    records.resize(h.points * h.record);
    std::string line;
    for (uint64_t p = 0; p < h.points; ++p) {
      do {
        if (!std::getline(in, line)) Fail(path, "ends after " + std::to_string(p) + " points");
      } while (line.find_first_not_of(" \t\r") == std::string::npos);
      std::istringstream ls(line);
      for (const auto& f : h.fields) {
        for (std::size_t k = 0; k < f.count; ++k) {
          std::string token;
          if (!(ls >> token)) Fail(path, "point " + std::to_string(p) + " has too few values");
          char* end = nullptr;
          const double v = std::strtod(token.c_str(), &end);
          if (end == token.c_str() || *end != '\0')
            Fail(path, "point " + std::to_string(p) + ": '" + token.substr(0, 20) + "'");
          uint8_t* out = records.data() + p * h.record + f.offset + k * f.size;
          if (&f != frgb && f.type == 'F' && f.size == 4) {
            const float x = static_cast<float>(v);
            std::memcpy(out, &x, 4);
          } else if (&f != frgb && f.type == 'F') {
            std::memcpy(out, &v, 8);
          } else if (&f == frgb) {
            // rgb is the packed 0x00RRGGBB integer in text whatever its declared type.
            const uint32_t x = Clamped<uint32_t>(v);
            std::memcpy(out, &x, 4);
          } else {
            // Integers are stored as their value clamped to the field's range (for 8 bytes,
            // to the largest double below it: 2^63 - 1 itself rounds up out of range).
            const int bits = 8 * static_cast<int>(f.size);
            const double c = std::isnan(v) ? 0 : v;
            uint64_t x = 0;
            if (f.type == 'U') {
              const double hi = bits == 64 ? 18446744073709549568.0 : std::ldexp(1.0, bits) - 1;
              x = static_cast<uint64_t>(std::clamp(c, 0.0, hi));
            } else {
              const double hi = bits == 64 ? 9223372036854774784.0 : std::ldexp(1.0, bits - 1) - 1;
              const int64_t signed_value =
                  static_cast<int64_t>(std::clamp(c, -std::ldexp(1.0, bits - 1), hi));
              std::memcpy(&x, &signed_value, 8);
            }
            std::memcpy(out, &x, f.size);  // little-endian low bytes
          }
        }
      }
    }
  }

  cloud::PointCloud c;
  c.xyz.reserve(h.points);
  if (fi) c.intensity.reserve(h.points);
  if (frgb) c.rgb.reserve(h.points);
  if (flabel) c.classification.reserve(h.points);
  for (uint64_t i = 0; i < h.points; ++i) {
    const uint8_t* p = records.data() + i * h.record;
    const Eigen::Vector3d q(Value(p + fx->offset, *fx), Value(p + fy->offset, *fy),
                            Value(p + fz->offset, *fz));
    // Unorganised PCD marks missing points with NaN; they are not points.
    if (!q.allFinite()) continue;
    c.xyz.push_back(q);
    if (fi) c.intensity.push_back(Clamped<uint16_t>(Value(p + fi->offset, *fi)));
    if (frgb) {
      uint32_t packed;  // PCL's packing: 0x00RRGGBB whatever the declared type
      std::memcpy(&packed, p + frgb->offset, 4);
      c.rgb.push_back({static_cast<uint16_t>(((packed >> 16) & 0xFF) * 257),
                       static_cast<uint16_t>(((packed >> 8) & 0xFF) * 257),
                       static_cast<uint16_t>((packed & 0xFF) * 257)});
    }
    if (flabel) c.classification.push_back(Clamped<uint8_t>(Value(p + flabel->offset, *flabel)));
  }
  return c;
}

}  // namespace lprnet::io
