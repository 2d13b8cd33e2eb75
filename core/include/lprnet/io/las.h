// ASPRS LAS 1.0-1.4 reader and writer (point formats 0-10) and LAZ (LASzip-compressed LAS,
// point formats 0-3 and 6-8), written here because Debian ships no LAS or LAZ library.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "lprnet/cloud/point_cloud.h"

namespace lprnet::io {

/// A variable-length record (VLR) or, when extended, an EVLR.
struct LasVlr {
  std::string user_id;
  uint16_t record_id = 0;
  std::string description;
  std::vector<uint8_t> data;
  bool extended = false;
};

/// The public header block, normalised across versions (64-bit counts always filled).
struct LasHeader {
  uint8_t version_major = 1;
  uint8_t version_minor = 4;
  uint16_t file_source_id = 0;
  uint16_t global_encoding = 0;
  std::array<uint8_t, 16> guid{};
  std::string system_id;
  std::string software;
  uint16_t creation_day = 0;
  uint16_t creation_year = 0;
  uint16_t header_size = 0;
  uint32_t offset_to_points = 0;
  uint32_t vlr_count = 0;
  uint8_t point_format = 0;
  uint16_t record_length = 0;
  uint64_t point_count = 0;
  std::array<uint64_t, 15> points_by_return{};
  std::array<double, 3> scale{0.001, 0.001, 0.001};
  std::array<double, 3> offset{0, 0, 0};
  std::array<double, 3> min{0, 0, 0};
  std::array<double, 3> max{0, 0, 0};
  uint64_t waveform_start = 0;
  uint64_t evlr_start = 0;
  uint32_t evlr_count = 0;
};

/// Everything in a LAS file except the points.
struct LasMetadata {
  LasHeader header;
  std::vector<LasVlr> vlrs;  ///< VLRs then EVLRs, in file order.
};

/// Which LAZ files are read and how to decompress others (one sentence for error messages).
std::string LazAdvice();

/// Minimum record length of each point data format 0-10.
std::size_t LasMinRecordLength(int point_format);

/// Options for reading.
struct LasReadOptions {
  bool attributes = true;               ///< false: coordinates only (faster, e.g. for bounds).
  bool resolve_crs = true;              ///< Resolve WKT / GeoKeys through PROJ (EPSG code, units).
  std::size_t chunk_points = 1u << 16;  ///< Records decoded per read.
};

/// Streams the points of one LAS file chunk by chunk; the file is never held in memory twice.
class LasReader {
 public:
  /// Opens a file; throws IoError with the reason if it is not a readable LAS or LAZ file.
  explicit LasReader(const std::string& path, const LasReadOptions& options = {});
  /// Parses a LAS image held in memory (used by the fuzzer and tests); data must outlive this.
  LasReader(const uint8_t* data, std::size_t size, const LasReadOptions& options = {});
  ~LasReader();
  LasReader(const LasReader&) = delete;
  LasReader& operator=(const LasReader&) = delete;

  /// Header, VLRs and EVLRs.
  const LasMetadata& metadata() const;
  /// CRS from the OGC WKT record or the GeoKeyDirectory (WKT wins when both exist).
  const cloud::Crs& crs() const;
  /// Attribute bits (cloud::Attribute) the file's points carry (whatever the read options).
  uint32_t attributes() const;
  /// Points not read yet.
  uint64_t remaining() const;
  /// True for LAZ: the records are LASzip-compressed (decoded chunk by chunk, in parallel).
  bool compressed() const;
  /// Replaces out's points with the next up to max_points points (attributes as in the file);
  /// returns how many were read, 0 at the end.
  std::size_t ReadChunk(cloud::PointCloud& out, std::size_t max_points);
  /// Replaces out with the next up to max_points records exactly as stored (decompressed for
  /// LAZ), record_length bytes each; returns how many, 0 at the end.
  std::size_t ReadRecords(std::vector<uint8_t>& out, std::size_t max_points);

 private:
  friend cloud::PointCloud ReadLas(const std::string&, LasMetadata*, const LasReadOptions&);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Reads a whole LAS file; metadata is filled when non-null.
cloud::PointCloud ReadLas(const std::string& path, LasMetadata* metadata = nullptr,
                          const LasReadOptions& options = {});

/// Options for writing.
struct LasWriteOptions {
  int point_format = -1;   ///< -1: the smallest format that carries the cloud's attributes.
  int version_minor = -1;  ///< -1: 2 (3 for formats 4-5) below 2^32 points, else 4.
  std::array<double, 3> scale{0.001, 0.001, 0.001};  ///< Millimetres by default.
  bool auto_offset = true;                           ///< Offset = rounded centre of the bounds.
  std::array<double, 3> offset{0, 0, 0};             ///< Used when auto_offset is false.
  uint16_t file_source_id = 0;
  uint16_t global_encoding = 0;  ///< GPS-time / waveform bits; the WKT bit is managed here.
  std::vector<LasVlr> vlrs;      ///< Carried records; CRS records are replaced by cloud.crs.
  std::string software = "lprnet";
  bool compress = false;            ///< LAZ: LASzip point-wise (formats 0-3) or layered (6-8).
  uint32_t laz_chunk_size = 50000;  ///< Points per LAZ chunk (LASzip's default).
};

/// Chooses the smallest point format that carries every attribute present in the cloud.
int LasChoosePointFormat(const cloud::PointCloud& cloud);

/// True when point format pf can store every attribute the cloud carries.
bool LasFormatCanStore(int pf, const cloud::PointCloud& cloud);

/// Oldest LAS 1.x minor version that defines point format pf.
int LasMinVersionMinor(int pf);

/// True when every point quantises to 32-bit integers at this scale and offset.
bool LasFits(const cloud::PointCloud& cloud, const std::array<double, 3>& scale,
             const std::array<double, 3>& offset);

/// Writes LAS or LAZ atomically (temp file + rename); throws IoError if a value does not fit.
void WriteLas(const std::string& path, const cloud::PointCloud& cloud,
              const LasWriteOptions& options = {});

}  // namespace lprnet::io
