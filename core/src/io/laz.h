// The LAZ container (internal): the LASzip VLR, the chunk table, and chunk-parallel decoding and
// encoding of point records. The entropy coding lives in laz_coder / laz_items.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "laz_items.h"

namespace lprnet::io::laz {

/// What the "laszip encoded" VLR (user id "laszip encoded", record 22204) says.
struct LaszipVlr {
  uint16_t compressor = 0;  ///< 2: point-wise chunked, 3: layered chunked
  uint32_t chunk_size = 0;  ///< points per chunk; 0xFFFFFFFF: variable (sizes in the table)
  std::vector<Item> items;
};

inline constexpr uint32_t kVariableChunks = 0xFFFFFFFFu;
inline constexpr uint32_t kDefaultChunkSize = 50000;  // what LASzip writes

/// Parses the VLR payload; throws std::runtime_error saying what is wrong or unsupported.
LaszipVlr ParseLaszipVlr(const std::vector<uint8_t>& data);
/// The VLR payload LASzip writes for point format pf with extra bytes per record.
std::vector<uint8_t> LaszipVlrData(int point_format, std::size_t extra, uint32_t chunk_size);

/// One chunk: where its bytes lie and which points it holds.
struct Chunk {
  uint64_t offset = 0, bytes = 0, first = 0, points = 0;
};

/// Reads the chunk table from table[0, size) (the bytes at the table offset onward) and lays
/// the chunks out from first_chunk; throws std::runtime_error when it disagrees with the file.
std::vector<Chunk> ParseChunkTable(const uint8_t* table, std::size_t size, uint64_t first_chunk,
                                   uint64_t table_offset, uint32_t chunk_size,
                                   uint64_t point_count);
/// The chunk table's bytes for chunks of these sizes (points per chunk for variable chunks).
std::vector<uint8_t> ChunkTableBytes(const std::vector<Chunk>& chunks, bool variable);

/// Threads the codec uses: LPRNET_LAZ_THREADS when set, else the machine's cores.
unsigned DefaultThreads();


/// Largest decoded chunk lprnet accepts (points x record length): LASzip writes 50 000 points
/// a chunk (3.4 MB at 67 bytes), so only a corrupt or exotic file reaches it.
inline constexpr uint64_t kMaxChunkBytes = uint64_t{64} << 20;
/// Most points a compressed byte can hold: the coder spends at least ~0.008 bits on a point
/// (all models saturated on one symbol), about 1 000 points a byte; 4x that margin. Bounds
/// what a small corrupt file can make the reader allocate.
inline constexpr uint64_t kMaxPointsPerByte = 4096;

}  // namespace lprnet::io::laz
