// PLY written here: no Debian PLY library, and PCL's reader drops float64 precision and error
// detail. Only the vertex element is kept; other elements are parsed past.
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "byte_io.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "text_util.h"

namespace lprnet::io {
namespace {

enum class Type { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };

bool ParseType(const std::string& s, Type* t) {
  static const std::pair<const char*, Type> kNames[] = {
      {"char", Type::kI8},    {"int8", Type::kI8},     {"uchar", Type::kU8},
      {"uint8", Type::kU8},   {"short", Type::kI16},   {"int16", Type::kI16},
      {"ushort", Type::kU16}, {"uint16", Type::kU16},  {"int", Type::kI32},
      {"int32", Type::kI32},  {"uint", Type::kU32},    {"uint32", Type::kU32},
      {"float", Type::kF32},  {"float32", Type::kF32}, {"double", Type::kF64},
      {"float64", Type::kF64}};
  for (const auto& [name, type] : kNames) {
    if (s == name) {
      *t = type;
      return true;
    }
  }
  return false;
}

std::size_t SizeOf(Type t) {
  switch (t) {
    case Type::kI8:
    case Type::kU8:
      return 1;
    case Type::kI16:
    case Type::kU16:
      return 2;
    case Type::kI32:
    case Type::kU32:
    case Type::kF32:
      return 4;
    case Type::kF64:
      return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  Type type = Type::kF32;
  bool is_list = false;
  Type count_type = Type::kU8;
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> properties;
};

// Reads one binary scalar, swapping bytes for big-endian files.
double DecodeBinary(const uint8_t* p, Type t, bool swap) {
  uint8_t b[8];
  const std::size_t n = SizeOf(t);
  for (std::size_t i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
  switch (t) {
    case Type::kI8:
      return static_cast<int8_t>(b[0]);
    case Type::kU8:
      return b[0];
    case Type::kI16:
      return detail::Get<int16_t>(b);
    case Type::kU16:
      return detail::Get<uint16_t>(b);
    case Type::kI32:
      return detail::Get<int32_t>(b);
    case Type::kU32:
      return detail::Get<uint32_t>(b);
    case Type::kF32:
      return detail::Get<float>(b);
    case Type::kF64:
      return detail::Get<double>(b);
  }
  return 0;
}

// Where each known vertex property goes.
enum class Target { kNone, kX, kY, kZ, kIntensity, kRed, kGreen, kBlue, kClass, kGps };

Target TargetOf(const std::string& name) {
  if (name == "x") return Target::kX;
  if (name == "y") return Target::kY;
  if (name == "z") return Target::kZ;
  if (name == "intensity" || name == "scalar_intensity") return Target::kIntensity;
  if (name == "red" || name == "r") return Target::kRed;
  if (name == "green" || name == "g") return Target::kGreen;
  if (name == "blue" || name == "b") return Target::kBlue;
  if (name == "classification" || name == "class" || name == "scalar_classification") {
    return Target::kClass;
  }
  if (name == "gps_time" || name == "scalar_gps_time") return Target::kGps;
  return Target::kNone;
}

}  // namespace

cloud::PointCloud ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path + "'");
  auto fail = [&](const std::string& why) -> IoError { return IoError("'" + path + "': " + why); };
  std::string line;
  if (!std::getline(in, line)) throw fail("file is empty");
  if (detail::Trim(line) != "ply") throw fail("not a PLY file (no 'ply' magic)");
  enum class Encoding { kAscii, kLittle, kBig } encoding = Encoding::kAscii;
  bool have_format = false;
  std::vector<Element> elements;
  while (true) {
    if (!std::getline(in, line)) throw fail("header ends before 'end_header'");
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "end_header") break;
    if (word == "format") {
      std::string f;
      ls >> f;
      if (f == "ascii")
        encoding = Encoding::kAscii;
      else if (f == "binary_little_endian")
        encoding = Encoding::kLittle;
      else if (f == "binary_big_endian")
        encoding = Encoding::kBig;
      else
        throw fail("unknown PLY format '" + f + "'");
      have_format = true;
    } else if (word == "element") {
      Element e;
      long long count = -1;
      ls >> e.name >> count;
      if (!ls || count < 0) throw fail("bad element line '" + line + "'");
      e.count = static_cast<uint64_t>(count);
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) throw fail("property before any element");
      Property p;
      std::string type;
      ls >> type;
      if (type == "list") {
        std::string count_type, item_type;
        ls >> count_type >> item_type >> p.name;
        p.is_list = true;
        if (!ParseType(count_type, &p.count_type) || !ParseType(item_type, &p.type)) {
          throw fail("bad list property '" + line + "'");
        }
      } else {
        ls >> p.name;
        if (!ParseType(type, &p.type)) throw fail("unknown property type '" + type + "'");
      }
      elements.back().properties.push_back(p);
    }  // comment / obj_info lines are ignored
  }
  if (!have_format) throw fail("missing 'format' line");
  const Element* vertex = nullptr;
  for (const auto& e : elements) {
    if (e.name == "vertex") vertex = &e;
  }
  if (!vertex) throw fail("no 'vertex' element");
  std::vector<Target> targets;
  bool has[10] = {};
  for (const auto& p : vertex->properties) {
    targets.push_back(p.is_list ? Target::kNone : TargetOf(p.name));
    has[static_cast<int>(targets.back())] = true;
  }
  if (!has[int(Target::kX)] || !has[int(Target::kY)] || !has[int(Target::kZ)]) {
    throw fail("vertex element lacks x, y or z");
  }

  cloud::PointCloud c;
  const uint64_t n = vertex->count;
  // Guard against absurd counts before allocating: every vertex needs at least one byte.
  const auto here = in.tellg();
  in.seekg(0, std::ios::end);
  const uint64_t remaining = static_cast<uint64_t>(in.tellg() - here);
  in.seekg(here);
  if (n > remaining) throw fail("vertex count " + std::to_string(n) + " exceeds the file size");
  // Every element's items need bytes the file holds (ASCII: a line each; binary: each
  // property's value or list length), or a tiny header could announce 2^62 empty items.
  double needed = 0;
  for (const auto& e : elements) {
    std::size_t item = encoding == Encoding::kAscii ? 1 : 0;
    for (const auto& p : e.properties)
      if (encoding != Encoding::kAscii) item += SizeOf(p.is_list ? p.count_type : p.type);
    if (item == 0 && e.count > 0)
      throw fail("element '" + e.name + "' has items but no properties");
    needed += static_cast<double>(e.count) * static_cast<double>(item);
  }
  if (needed > static_cast<double>(remaining))
    throw fail("the elements the header announces need more bytes than the file holds");
  c.xyz.resize(n);
  if (has[int(Target::kIntensity)]) c.intensity.resize(n);
  if (has[int(Target::kRed)] || has[int(Target::kGreen)] || has[int(Target::kBlue)])
    c.rgb.resize(n);
  if (has[int(Target::kClass)]) c.classification.resize(n);
  if (has[int(Target::kGps)]) c.gps_time.resize(n);
  bool rgb_16bit = false;
  for (const auto& p : vertex->properties) {
    if (TargetOf(p.name) == Target::kRed) rgb_16bit = SizeOf(p.type) > 1 && p.type != Type::kF32;
  }

  auto store = [&](uint64_t i, Target t, double v, const std::string& name) {
    switch (t) {
      case Target::kX:
      case Target::kY:
      case Target::kZ:
        if (!std::isfinite(v)) {
          throw fail("vertex " + std::to_string(i) + ": " + name + " is not finite");
        }
        c.xyz[i][static_cast<int>(t) - static_cast<int>(Target::kX)] = v;
        break;
      case Target::kIntensity:
        c.intensity[i] = detail::ClampU16(v);
        break;
      case Target::kRed:
      case Target::kGreen:
      case Target::kBlue: {
        const uint16_t value = rgb_16bit ? detail::ClampU16(v) : detail::ClampU16(v * 257.0);
        c.rgb[i][static_cast<int>(t) - static_cast<int>(Target::kRed)] = value;
        break;
      }
      case Target::kClass:
        // NaN has no class (casting it is undefined: found by ply_fuzzer).
        c.classification[i] = std::isnan(v) ? 0 : static_cast<uint8_t>(std::clamp(v, 0.0, 255.0));
        break;
      case Target::kGps:
        c.gps_time[i] = v;
        break;
      case Target::kNone:
        break;
    }
  };

  if (encoding == Encoding::kAscii) {
    for (const auto& e : elements) {
      const bool is_vertex = &e == vertex;
      for (uint64_t i = 0; i < e.count; ++i) {
        if (!std::getline(in, line)) {
          throw fail("file ends in element '" + e.name + "' at item " + std::to_string(i));
        }
        detail::NumberScanner scan(line);
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
          const auto& p = e.properties[k];
          double v;
          if (!scan.Next(&v)) {
            throw fail("line for " + e.name + " " + std::to_string(i) + " has too few values");
          }
          if (p.is_list) {
            if (!(v >= 0 && v <= static_cast<double>(line.size())))
              throw fail("bad list length in " + e.name);
            for (long j = 0; j < static_cast<long>(v); ++j) {
              double ignored;
              if (!scan.Next(&ignored)) throw fail("short list in " + e.name);
            }
          } else if (is_vertex) {
            store(i, targets[k], v, p.name);
          }
        }
      }
      if (is_vertex) break;
    }
    return c;
  }

  const bool swap = encoding == Encoding::kBig;
  std::vector<uint8_t> record;
  for (const auto& e : elements) {
    const bool is_vertex = &e == vertex;
    bool fixed = true;
    std::size_t size = 0;
    for (const auto& p : e.properties) {
      fixed &= !p.is_list;
      size += SizeOf(p.type);
    }
    for (uint64_t i = 0; i < e.count; ++i) {
      if (fixed) {
        record.resize(size);
        if (!in.read(reinterpret_cast<char*>(record.data()), size)) {
          throw fail("file ends in element '" + e.name + "' at item " + std::to_string(i));
        }
        std::size_t off = 0;
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
          if (is_vertex)
            store(i, targets[k], DecodeBinary(&record[off], e.properties[k].type, swap),
                  e.properties[k].name);
          off += SizeOf(e.properties[k].type);
        }
        continue;
      }
      for (std::size_t k = 0; k < e.properties.size(); ++k) {
        const auto& p = e.properties[k];
        uint8_t b[8];
        const std::size_t head = SizeOf(p.is_list ? p.count_type : p.type);
        if (!in.read(reinterpret_cast<char*>(b), head))
          throw fail("file ends in element '" + e.name + "'");
        const double v = DecodeBinary(b, p.is_list ? p.count_type : p.type, swap);
        if (p.is_list) {
          if (!(v >= 0 && v <= static_cast<double>(remaining)))
            throw fail("bad list length in " + e.name);
          in.seekg(static_cast<std::streamoff>(v) * SizeOf(p.type), std::ios::cur);
        } else if (is_vertex) {
          store(i, targets[k], v, p.name);
        }
      }
    }
    if (is_vertex) break;
  }
  return c;
}

void WritePly(const std::string& path, const cloud::PointCloud& c, bool ascii) {
  c.CheckConsistent();
  std::ostringstream h;
  h << "ply\nformat " << (ascii ? "ascii" : "binary_little_endian") << " 1.0\n"
    << "comment written by lprnet\n";
  if (!c.crs.Empty()) h << "comment crs " << c.crs.Describe().substr(0, 200) << "\n";
  h << "element vertex " << c.size() << "\n"
    << "property double x\nproperty double y\nproperty double z\n";
  if (!c.intensity.empty()) h << "property ushort intensity\n";
  if (!c.rgb.empty()) h << "property ushort red\nproperty ushort green\nproperty ushort blue\n";
  if (!c.classification.empty()) h << "property uchar classification\n";
  if (!c.gps_time.empty()) h << "property double gps_time\n";
  h << "end_header\n";
  detail::AtomicFile out(path);
  const std::string header = h.str();
  out.Write(header.data(), header.size());
  std::vector<uint8_t> buf;
  std::string text;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (ascii) {
      text.clear();
      for (int k = 0; k < 3; ++k) {
        if (k) text += ' ';
        detail::AppendDouble(text, c.xyz[i][k]);
      }
      if (!c.intensity.empty()) text += ' ' + std::to_string(c.intensity[i]);
      for (std::size_t k = 0; !c.rgb.empty() && k < 3; ++k)
        text += ' ' + std::to_string(c.rgb[i][k]);
      if (!c.classification.empty()) text += ' ' + std::to_string(c.classification[i]);
      if (!c.gps_time.empty()) {
        text += ' ';
        detail::AppendDouble(text, c.gps_time[i]);
      }
      text += '\n';
      out.Write(text.data(), text.size());
      continue;
    }
    buf.clear();
    auto put = [&buf](auto v) {
      const auto* p = reinterpret_cast<const uint8_t*>(&v);
      buf.insert(buf.end(), p, p + sizeof(v));
    };
    for (int k = 0; k < 3; ++k) put(c.xyz[i][k]);
    if (!c.intensity.empty()) put(c.intensity[i]);
    for (std::size_t k = 0; !c.rgb.empty() && k < 3; ++k) put(c.rgb[i][k]);
    if (!c.classification.empty()) put(c.classification[i]);
    if (!c.gps_time.empty()) put(c.gps_time[i]);
    out.Write(buf.data(), buf.size());
  }
  out.Commit();
}

}  // namespace lprnet::io
