#include "lprnet/wire/wire.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "lprnet/io/crs.h"

namespace lprnet::wire {
namespace {

static_assert(sizeof(float) == 4, "float32 on the wire");

// Every supported target is little-endian (x86-64, aarch64), which is the wire order.
template <typename T>
void AppendRaw(std::string& out, const T* values, std::size_t n) {
  out.append(reinterpret_cast<const char*>(values), n * sizeof(T));
}

uint32_t ChunkAttributes(const v1::PointChunk& c) {
  return (c.intensity().empty() ? 0u : cloud::kAttrIntensity) |
         (c.classification().empty() ? 0u : cloud::kAttrClassification) |
         (c.rgb().empty() ? 0u : cloud::kAttrRgb) |
         (c.number_of_returns().empty() ? 0u : cloud::kAttrNumberOfReturns);
}

}  // namespace

std::string ReadTextFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

const char* RoleName(v1::Role role) {
  switch (role) {
    case v1::ROLE_SOURCE:
      return "source";
    case v1::ROLE_TARGET:
      return "target";
    case v1::ROLE_TRAINING:
      return "training";
    default:
      return "unspecified";
  }
}

v1::CloudHeader MakeHeader(const cloud::PointCloud& c, v1::Role role, const std::string& name) {
  v1::CloudHeader h;
  h.set_role(role);
  h.set_crs(!c.crs.wkt.empty() ? c.crs.wkt
            : c.crs.epsg > 0   ? "EPSG:" + std::to_string(c.crs.epsg)
                               : std::string());
  if (c.crs.vertical_epsg > 0) h.set_vertical_crs("EPSG:" + std::to_string(c.crs.vertical_epsg));
  h.set_linear_unit_m(c.crs.linear_unit_m);
  h.set_expected_points(c.size());
  h.set_name(name);
  return h;
}

bool EncodeCloud(const cloud::PointCloud& c, v1::Role role, uint32_t index,
                 const std::function<bool(v1::PointChunk&)>& emit) {
  v1::PointChunk chunk;
  std::vector<float> xyz;
  uint64_t sequence = 0;
  for (std::size_t begin = 0; begin < c.size(); begin += kPointsPerChunk) {
    const std::size_t end = std::min(c.size(), begin + kPointsPerChunk);
    // The origin is the rounded centre of the chunk's box, so offsets stay small.
    Eigen::Vector3d lo = c.xyz[begin], hi = c.xyz[begin];
    for (std::size_t i = begin; i < end; ++i) {
      lo = lo.cwiseMin(c.xyz[i]);
      hi = hi.cwiseMax(c.xyz[i]);
    }
    const Eigen::Vector3d origin = (0.5 * (lo + hi)).array().round();
    xyz.resize(3 * (end - begin));
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d d = c.xyz[i] - origin;
      for (int k = 0; k < 3; ++k) xyz[3 * (i - begin) + k] = static_cast<float>(d[k]);
    }
    chunk.Clear();
    chunk.set_role(role);
    chunk.set_cloud(index);
    chunk.set_sequence(sequence++);
    chunk.set_origin_x(origin.x());
    chunk.set_origin_y(origin.y());
    chunk.set_origin_z(origin.z());
    AppendRaw(*chunk.mutable_xyz(), xyz.data(), xyz.size());
    if (!c.intensity.empty())
      AppendRaw(*chunk.mutable_intensity(), c.intensity.data() + begin, end - begin);
    if (!c.classification.empty())
      AppendRaw(*chunk.mutable_classification(), c.classification.data() + begin, end - begin);
    if (!c.rgb.empty()) AppendRaw(*chunk.mutable_rgb(), c.rgb[begin].data(), 3 * (end - begin));
    if (!c.number_of_returns.empty()) {
      AppendRaw(*chunk.mutable_number_of_returns(), c.number_of_returns.data() + begin,
                end - begin);
    }
    if (!emit(chunk)) return false;
  }
  return true;
}

cloud::Crs CrsFromHeader(const v1::CloudHeader& h) {
  cloud::Crs crs;
  try {
    if (!h.crs().empty()) crs = io::CrsFromUserString(h.crs());
    if (!h.vertical_crs().empty()) crs.vertical_epsg = io::CrsFromUserString(h.vertical_crs()).epsg;
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string(RoleName(h.role())) + " CRS: " + e.what());
  }
  if (h.linear_unit_m() != 0) {
    if (!(h.linear_unit_m() >= 1e-3 && h.linear_unit_m() <= 1e3))
      throw std::invalid_argument(std::string(RoleName(h.role())) +
                                  " linear_unit_m must be 0 or 0.001..1000 metres per unit");
    crs.linear_unit_m = h.linear_unit_m();
  }
  return crs;
}

CloudAssembler::CloudAssembler(const v1::CloudHeader& header, std::size_t max_points)
    : header_(header), max_points_(max_points) {
  cloud_.crs = CrsFromHeader(header);
}

void CloudAssembler::Grow(std::size_t n) {
  cloud::PointCloud bigger;
  bigger.Allocate(n, attributes_);  // on huge pages: page faults dominated ingestion
  bigger.crs = cloud_.crs;
  std::copy_n(cloud_.xyz.begin(), count_, bigger.xyz.begin());
  if (attributes_ & cloud::kAttrIntensity)
    std::copy_n(cloud_.intensity.begin(), count_, bigger.intensity.begin());
  if (attributes_ & cloud::kAttrClassification)
    std::copy_n(cloud_.classification.begin(), count_, bigger.classification.begin());
  if (attributes_ & cloud::kAttrRgb) std::copy_n(cloud_.rgb.begin(), count_, bigger.rgb.begin());
  if (attributes_ & cloud::kAttrNumberOfReturns) {
    std::copy_n(cloud_.number_of_returns.begin(), count_, bigger.number_of_returns.begin());
  }
  cloud_ = std::move(bigger);
}

void CloudAssembler::Resize(std::size_t n) {
  cloud_.xyz.resize(n);
  if (attributes_ & cloud::kAttrIntensity) cloud_.intensity.resize(n);
  if (attributes_ & cloud::kAttrClassification) cloud_.classification.resize(n);
  if (attributes_ & cloud::kAttrRgb) cloud_.rgb.resize(n);
  if (attributes_ & cloud::kAttrNumberOfReturns) cloud_.number_of_returns.resize(n);
}

std::string CloudAssembler::Add(const v1::PointChunk& c) {
  const std::string who =
      std::string(RoleName(c.role())) + " chunk " + std::to_string(c.sequence());
  if (c.sequence() != next_sequence_) {
    return who + (c.sequence() < next_sequence_ ? " is a duplicate" : " is out of order") +
           " (expected sequence " + std::to_string(next_sequence_) + ")";
  }
  if (c.xyz().size() % 12 != 0) return who + ": xyz is not a whole number of float32 triples";
  const std::size_t n = c.xyz().size() / 12;
  if (n == 0) return who + " has no points";
  if (!std::isfinite(c.origin_x()) || !std::isfinite(c.origin_y()) ||
      !std::isfinite(c.origin_z())) {
    return who + ": origin is not finite";
  }
  const uint32_t bits = ChunkAttributes(c);
  if (next_sequence_ == 0) {
    attributes_ = bits;
  } else if (bits != attributes_) {
    return who + " carries other attributes than the first chunk";
  }
  if ((!c.intensity().empty() && c.intensity().size() != 2 * n) ||
      (!c.classification().empty() && c.classification().size() != n) ||
      (!c.rgb().empty() && c.rgb().size() != 6 * n) ||
      (!c.number_of_returns().empty() && c.number_of_returns().size() != n)) {
    return who + ": an attribute's length does not match its " + std::to_string(n) + " points";
  }
  if (count_ + n > max_points_) {
    return std::string(RoleName(c.role())) + " cloud exceeds the server's limit of " +
           std::to_string(max_points_) + " points";
  }
  if (header_.expected_points() > 0 && count_ + n > header_.expected_points()) {
    return who + " goes beyond the " + std::to_string(header_.expected_points()) +
           " points the header announced";
  }
  const Eigen::Vector3d origin(c.origin_x(), c.origin_y(), c.origin_z());
  const std::size_t first = count_;
  if (first + n > cloud_.xyz.size()) {
    // Memory follows what arrived, never what a header announced: at most twice the points
    // received (and 1 M points to start), up to the announced count.
    std::size_t size = std::max({first + n, 2 * cloud_.xyz.size(), std::size_t{1} << 20});
    if (header_.expected_points() > 0)
      size = std::min<std::size_t>(size, header_.expected_points());
    size = std::min(size, max_points_);
    Grow(size);
  }
  const char* raw = c.xyz().data();
  for (std::size_t i = 0; i < n; ++i) {
    float p[3];
    std::memcpy(p, raw + 12 * i, 12);  // the payload need not be aligned
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      return who + ": point " + std::to_string(i) + " has a NaN or infinite coordinate";
    }
    cloud_.xyz[first + i] = origin + Eigen::Vector3d(p[0], p[1], p[2]);
  }
  if (bits & cloud::kAttrIntensity) {
    std::memcpy(cloud_.intensity.data() + first, c.intensity().data(), 2 * n);
  }
  if (bits & cloud::kAttrClassification) {
    std::memcpy(cloud_.classification.data() + first, c.classification().data(), n);
  }
  if (bits & cloud::kAttrRgb) {
    std::memcpy(cloud_.rgb[first].data(), c.rgb().data(), 6 * n);
  }
  if (bits & cloud::kAttrNumberOfReturns) {
    std::memcpy(cloud_.number_of_returns.data() + first, c.number_of_returns().data(), n);
  }
  count_ += n;
  ++next_sequence_;
  return "";
}

std::string CloudAssembler::Finish() const {
  const std::string role = RoleName(header_.role());
  if (header_.expected_points() > 0 && count_ != header_.expected_points()) {
    return role + " cloud ended after " + std::to_string(count_) + " of the " +
           std::to_string(header_.expected_points()) + " points its header announced";
  }
  return "";
}

cloud::PointCloud CloudAssembler::Take() {
  Resize(count_);
  return std::move(cloud_);
}

}  // namespace lprnet::wire
