// LASzip's per-item point compressors (internal): point-wise version 2 (POINT10, GPSTIME11,
// RGB12, BYTE; WAVEPACKET13 has only version 1) and layered version 3 (POINT14, RGB14,
// RGBNIR14, WAVEPACKET14, BYTE14). A chunk is
// self-contained: its first record is stored raw and every model starts fresh, which is what
// lets chunks decode in parallel.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace lprnet::io::laz {

/// LASzip item types (the VLR's item list).
enum ItemType : uint16_t {
  kByte = 0,
  kPoint10 = 6,
  kGpsTime11 = 7,
  kRgb12 = 8,
  kWavePacket13 = 9,
  kPoint14 = 10,
  kRgb14 = 11,
  kRgbNir14 = 12,
  kWavePacket14 = 13,
  kByte14 = 14,
};

/// One entry of the item list: what a stretch of the record holds and its compressor version.
struct Item {
  uint16_t type = 0, size = 0, version = 0;
};

/// The item list LASzip writes for point format pf with extra bytes per record.
std::vector<Item> ItemsFor(int point_format, std::size_t extra_bytes);

/// "" when this codec reads the list; otherwise why not (an unsupported item or version).
std::string WhyUnsupported(const std::vector<Item>& items);

/// True when the list uses layered (version 3) compression.
bool Layered(const std::vector<Item>& items);

/// Decodes one chunk of n records (record length rl) from data[0, size) into out.
/// Throws std::runtime_error saying what was wrong when the chunk is corrupt or short.
void DecodeChunk(const std::vector<Item>& items, const uint8_t* data, std::size_t size,
                 std::size_t n, uint8_t* out, std::size_t rl);

/// Encodes n records (n >= 1) as one chunk, appended to out.
void EncodeChunk(const std::vector<Item>& items, const uint8_t* records, std::size_t n,
                 std::size_t rl, std::vector<uint8_t>& out);

}  // namespace lprnet::io::laz
