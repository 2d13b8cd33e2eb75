#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "byte_io.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"
#include "text_util.h"

namespace lprnet::io {
namespace {

enum Column { kSkip = -1, kX, kY, kZ, kIntensity, kRed, kGreen, kBlue, kClass, kGps };

Column ColumnFromName(std::string name) {
  std::transform(name.begin(), name.end(), name.begin(), ::tolower);
  if (!name.empty() && (name[0] == '/' || name[0] == '#'))
    name.erase(0, name.find_first_not_of("/# "));
  if (name == "x" || name == "easting") return kX;
  if (name == "y" || name == "northing") return kY;
  if (name == "z" || name == "elevation" || name == "height") return kZ;
  if (name == "i" || name == "intensity") return kIntensity;
  if (name == "r" || name == "red") return kRed;
  if (name == "g" || name == "green") return kGreen;
  if (name == "b" || name == "blue") return kBlue;
  if (name == "classification" || name == "class" || name == "c") return kClass;
  if (name == "gps_time" || name == "gpstime" || name == "t" || name == "time") return kGps;
  return kSkip;
}

// A header names x, y and z, and no column twice (a repeated one gave an attribute two values
// a point: found by xyz_fuzzer).
bool ValidColumns(const std::vector<Column>& columns) {
  int seen[kGps + 1] = {};
  for (Column col : columns)
    if (col != kSkip && ++seen[col] > 1) return false;
  return seen[kX] && seen[kY] && seen[kZ];
}

std::vector<Column> DefaultColumns(std::size_t n) {
  switch (n) {
    case 3:
      return {kX, kY, kZ};
    case 4:
      return {kX, kY, kZ, kIntensity};
    case 6:
      return {kX, kY, kZ, kRed, kGreen, kBlue};
    case 7:
      return {kX, kY, kZ, kIntensity, kRed, kGreen, kBlue};
    default:
      break;
  }
  std::vector<Column> cols = {kX, kY, kZ};
  cols.resize(n, kSkip);
  return cols;
}

}  // namespace

cloud::PointCloud ReadXyz(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IoError("cannot open '" + path + "'");
  auto fail = [&](std::size_t line_no, const std::string& why) {
    return IoError("'" + path + "' line " + std::to_string(line_no) + ": " + why);
  };
  cloud::PointCloud c;
  std::vector<Column> columns;
  std::string line;
  std::size_t line_no = 0;
  std::vector<double> values;
  bool rgb_8bit = true;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string_view t = detail::Trim(line);
    if (t.empty() || t[0] == '#' || (t.size() > 1 && t[0] == '/' && t[1] == '/')) {
      // A commented header line such as "//X,Y,Z" may still name the columns.
      if (columns.empty() && c.empty() && t.size() > 2 && t[0] == '/') {
        detail::NumberScanner scan(t.substr(2));
        std::string_view tok;
        std::vector<Column> named;
        while (scan.NextToken(&tok)) named.push_back(ColumnFromName(std::string(tok)));
        if (named.size() >= 3 && named[0] == kX && ValidColumns(named)) columns = named;
      }
      continue;
    }
    detail::NumberScanner scan(t);
    std::string_view tok;
    values.clear();
    std::vector<std::string_view> tokens;
    while (scan.NextToken(&tok)) tokens.push_back(tok);
    bool numeric = true;
    for (auto tk : tokens) {
      double v;
      numeric &= detail::NumberScanner::ParseDouble(tk, &v);
      values.push_back(v);
    }
    if (!numeric) {
      if (c.empty() && columns.empty()) {  // a header naming the columns
        for (auto tk : tokens) columns.push_back(ColumnFromName(std::string(tk)));
        if (!ValidColumns(columns)) {
          throw fail(line_no,
                     "header does not name x, y and z columns once each (nor any "
                     "other column more than once)");
        }
        continue;
      }
      throw fail(line_no, "not a number in '" + std::string(t.substr(0, 80)) + "'");
    }
    if (columns.empty()) {
      if (tokens.size() < 3) throw fail(line_no, "fewer than 3 values");
      columns = DefaultColumns(tokens.size());
    }
    if (tokens.size() < columns.size()) {
      throw fail(line_no, "expected " + std::to_string(columns.size()) + " values, found " +
                              std::to_string(tokens.size()));
    }
    const bool has_rgb = std::any_of(columns.begin(), columns.end(), [](Column col) {
      return col == kRed || col == kGreen || col == kBlue;
    });
    Eigen::Vector3d p(0, 0, 0);
    std::array<uint16_t, 3> rgb{0, 0, 0};
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const double v = values[k];
      switch (columns[k]) {
        case kX:
        case kY:
        case kZ:
          if (!std::isfinite(v)) {
            throw fail(line_no, "coordinate '" + std::string(tokens[k]) + "' is not finite");
          }
          p[columns[k]] = v;
          break;
        case kIntensity:
          c.intensity.push_back(detail::ClampU16(v));
          break;
        case kRed:
        case kGreen:
        case kBlue:
          if (v > 255) rgb_8bit = false;
          rgb[columns[k] - kRed] = detail::ClampU16(v);
          break;
        case kClass:
          c.classification.push_back(
              std::isnan(v) ? 0 : static_cast<uint8_t>(std::clamp(v, 0.0, 255.0)));
          break;
        case kGps:
          c.gps_time.push_back(v);
          break;
        case kSkip:
          break;
      }
    }
    if (has_rgb) c.rgb.push_back(rgb);
    c.xyz.push_back(p);
  }
  if (c.empty()) throw IoError("'" + path + "': no points");
  // 8-bit text colours are widened to LAS's 16-bit range.
  if (!c.rgb.empty() && rgb_8bit) {
    for (auto& px : c.rgb)
      for (auto& ch : px) ch = static_cast<uint16_t>(ch * 257);
  }
  return c;
}

void WriteXyz(const std::string& path, const cloud::PointCloud& c) {
  c.CheckConsistent();
  detail::AtomicFile out(path);
  std::string header = "# x y z";
  if (!c.intensity.empty()) header += " intensity";
  if (!c.rgb.empty()) header += " red green blue";
  header += "\n";
  out.Write(header.data(), header.size());
  std::string text;
  for (std::size_t i = 0; i < c.size(); ++i) {
    text.clear();
    for (int k = 0; k < 3; ++k) {
      if (k) text += ' ';
      detail::AppendDouble(text, c.xyz[i][k]);
    }
    if (!c.intensity.empty()) text += ' ' + std::to_string(c.intensity[i]);
    for (std::size_t k = 0; !c.rgb.empty() && k < 3; ++k) text += ' ' + std::to_string(c.rgb[i][k]);
    text += '\n';
    out.Write(text.data(), text.size());
  }
  out.Commit();
}

}  // namespace lprnet::io
