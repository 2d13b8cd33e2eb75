#include "lprnet/cloud/point_cloud.h"

#include <sys/mman.h>

#include <cstdint>
#include <stdexcept>

#include "lprnet/cloud/large_buffer.h"

namespace lprnet::cloud {

void AdviseHugePages(const void* data, std::size_t bytes) {
  constexpr std::size_t kHuge = std::size_t{2} << 20;
  if (bytes < 4 * kHuge) return;
  const auto begin = reinterpret_cast<std::uintptr_t>(data);
  const std::uintptr_t aligned = (begin + kHuge - 1) & ~(kHuge - 1);
  const std::uintptr_t end = (begin + bytes) & ~(kHuge - 1);
  if (end > aligned) ::madvise(reinterpret_cast<void*>(aligned), end - aligned, MADV_HUGEPAGE);
}

namespace {

// Visits every per-point attribute as a member pointer with its values per point (0 = the
// cloud's extra_bytes_stride), so that the bookkeeping below is written once for all of them
// and can walk several clouds in lockstep.
template <typename F>
void ForEachAttribute(F&& f) {
  f("intensity", &PointCloud::intensity, 1, kAttrIntensity);
  f("return_number", &PointCloud::return_number, 1, kAttrReturnNumber);
  f("number_of_returns", &PointCloud::number_of_returns, 1, kAttrNumberOfReturns);
  f("classification", &PointCloud::classification, 1, kAttrClassification);
  f("flags", &PointCloud::flags, 1, kAttrFlags);
  f("scan_angle", &PointCloud::scan_angle_deg, 1, kAttrScanAngle);
  f("user_data", &PointCloud::user_data, 1, kAttrUserData);
  f("point_source_id", &PointCloud::point_source_id, 1, kAttrPointSourceId);
  f("gps_time", &PointCloud::gps_time, 1, kAttrGpsTime);
  f("rgb", &PointCloud::rgb, 1, kAttrRgb);
  f("nir", &PointCloud::nir, 1, kAttrNir);
  f("waveform", &PointCloud::waveform, kWaveformBytes, kAttrWaveform);
  f("extra_bytes", &PointCloud::extra_bytes, 0, kAttrExtraBytes);
}

std::size_t Stride(const PointCloud& c, std::size_t stride) {
  return stride ? stride : c.extra_bytes_stride;
}

}  // namespace

std::string Crs::Describe() const {
  if (epsg != 0) return "EPSG:" + std::to_string(epsg);
  return wkt;
}

uint32_t PointCloud::Attributes() const {
  uint32_t bits = 0;
  ForEachAttribute([&](const char*, auto member, std::size_t, uint32_t bit) {
    if (!(this->*member).empty()) bits |= bit;
  });
  return bits;
}

void PointCloud::Allocate(std::size_t n, uint32_t attributes, std::size_t extra_stride) {
  extra_bytes_stride = (attributes & kAttrExtraBytes) ? extra_stride : 0;
  ResizeLarge(xyz, n);
  ForEachAttribute([&](const char*, auto member, std::size_t stride, uint32_t bit) {
    auto& v = this->*member;
    if (attributes & bit) {
      ResizeLarge(v, n * Stride(*this, stride));
    } else {
      v.clear();
      v.shrink_to_fit();
    }
  });
}

void PointCloud::Reserve(std::size_t n) {
  ForEachAttribute([&](const char*, auto member, std::size_t stride, uint32_t) {
    auto& v = this->*member;
    if (!v.empty()) v.reserve(n * Stride(*this, stride));
  });
  xyz.reserve(n);
}

void PointCloud::CheckConsistent() const {
  ForEachAttribute([&](const char* name, auto member, std::size_t stride, uint32_t) {
    const auto& v = this->*member;
    const std::size_t s = Stride(*this, stride);
    if (!v.empty() && (s == 0 || v.size() != xyz.size() * s)) {
      throw std::logic_error(std::string("point cloud attribute '") + name + "' has " +
                             std::to_string(v.size()) + " values for " +
                             std::to_string(xyz.size()) + " points");
    }
  });
}

Bounds PointCloud::ComputeBounds() const {
  Bounds b;
  for (const auto& p : xyz) b.Extend(p);
  return b;
}

void PointCloud::Append(const PointCloud& other) {
  const std::size_t old = size();
  const std::size_t n = other.size();
  if (n == 0) return;
  if (old == 0) extra_bytes_stride = other.extra_bytes_stride;
  if (extra_bytes_stride != other.extra_bytes_stride) {
    throw std::invalid_argument("Append: clouds carry different extra-byte layouts");
  }
  ForEachAttribute([&](const char*, auto member, std::size_t stride, uint32_t) {
    auto& dst = this->*member;
    const auto& src = other.*member;
    const std::size_t s = Stride(*this, stride);
    if (src.empty() && dst.empty()) return;
    if (dst.empty()) dst.resize(old * s);  // present from now on: earlier points get zeros
    if (src.empty()) {
      dst.resize((old + n) * s);
    } else {
      dst.insert(dst.end(), src.begin(), src.end());
    }
  });
  xyz.insert(xyz.end(), other.xyz.begin(), other.xyz.end());
}

void PointCloud::AppendPointFrom(const PointCloud& other, std::size_t i) {
  xyz.push_back(other.xyz[i]);
  ForEachAttribute([&](const char*, auto member, std::size_t stride, uint32_t) {
    const auto& src = other.*member;
    if (src.empty()) return;
    const std::size_t s = Stride(other, stride);
    auto& dst = this->*member;
    dst.insert(dst.end(), src.begin() + i * s, src.begin() + (i + 1) * s);
  });
}

void PointCloud::Filter(const std::vector<bool>& keep) {
  if (keep.size() != size())
    throw std::invalid_argument("Filter: mask size differs from cloud size");
  auto compact = [&](auto& v, std::size_t s) {
    std::size_t out = 0;
    for (std::size_t i = 0; i < keep.size(); ++i) {
      if (!keep[i]) continue;
      if (out != i) std::copy(v.begin() + i * s, v.begin() + (i + 1) * s, v.begin() + out * s);
      ++out;
    }
    v.resize(out * s);
  };
  ForEachAttribute([&](const char*, auto member, std::size_t stride, uint32_t) {
    auto& v = this->*member;
    if (!v.empty()) compact(v, Stride(*this, stride));
  });
  compact(xyz, 1);
}

std::vector<std::string> AttributeNames(uint32_t attributes) {
  std::vector<std::string> names;
  ForEachAttribute([&](const char* name, auto, std::size_t, uint32_t bit) {
    if (attributes & bit) names.emplace_back(name);
  });
  return names;
}

std::vector<std::string> PointCloud::AttributeNames() const {
  return cloud::AttributeNames(Attributes());
}

}  // namespace lprnet::cloud
