// Point clouds on the wire: float64 clouds cut into PointChunk messages (float32 offsets from a
// float64 origin per chunk, under 1 MiB each) and assembled back with every check the service
// promises (order, finiteness, counts, consistent attributes).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/v1/points.pb.h"

namespace lprnet::wire {

/// Points per chunk: 22 bytes a point at most (xyz, intensity, class, rgb, returns) -> ~880 KB.
constexpr std::size_t kPointsPerChunk = 40000;

/// The header describing a cloud (CRS as WKT or "EPSG:n", units, count).
v1::CloudHeader MakeHeader(const cloud::PointCloud& cloud, v1::Role role, const std::string& name);

/// Cuts a cloud into chunks of its role and index; emit may take the chunk's contents (Swap)
/// and returns false to stop early (a broken stream). Carries intensity, classification and
/// RGB where the cloud has them.
bool EncodeCloud(const cloud::PointCloud& cloud, v1::Role role, uint32_t index,
                 const std::function<bool(v1::PointChunk&)>& emit);

/// The CRS a header names (empty when it names none); throws std::invalid_argument if PROJ
/// does not understand it.
cloud::Crs CrsFromHeader(const v1::CloudHeader& header);

/// Collects the chunks of one cloud. Add returns "" or the reason the chunk is refused.
class CloudAssembler {
 public:
  CloudAssembler() = default;
  /// max_points: refuse clouds larger than this (also checked against expected_points).
  CloudAssembler(const v1::CloudHeader& header, std::size_t max_points);
  std::string Add(const v1::PointChunk& chunk);
  /// "" when the cloud is complete (the expected count, if one was given, was reached).
  std::string Finish() const;
  std::size_t size() const { return count_; }
  /// The assembled cloud (moved out) with the header's CRS.
  cloud::PointCloud Take();
  /// Points the arrays hold room for now (what memory the upload costs).
  std::size_t capacity() const { return cloud_.xyz.size(); }

 private:
  v1::CloudHeader header_;
  std::size_t max_points_ = 0;
  uint64_t next_sequence_ = 0;
  uint32_t attributes_ = 0;  // fixed by the first chunk
  std::size_t count_ = 0;    // points received (the arrays may be longer)
  cloud::PointCloud cloud_;
  void Resize(std::size_t n);
  void Grow(std::size_t n);  // fresh arrays of n points holding the count_ received
};

/// A whole text file (PEM certificates and keys, JSON); throws std::runtime_error naming it.
std::string ReadTextFile(const std::string& path);

/// Name of a role for messages ("source", "target", "training").
const char* RoleName(v1::Role role);

}  // namespace lprnet::wire
