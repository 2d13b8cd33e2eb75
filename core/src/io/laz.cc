#include "laz.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <stdexcept>
#include <thread>

#include "byte_io.h"
#include "laz_coder.h"

namespace lprnet::io::laz {
namespace {

using detail::Get;
using detail::Put;

template <typename T>
void Append(std::vector<uint8_t>& out, T v) {
  uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.insert(out.end(), b, b + sizeof(T));
}

}  // namespace

unsigned DefaultThreads() {
  // LPRNET_LAZ_THREADS caps the codec's threads (benchmarks, shared machines).
  if (const char* env = std::getenv("LPRNET_LAZ_THREADS")) {
    const long n = std::strtol(env, nullptr, 10);
    if (n >= 1) return static_cast<unsigned>(std::min<long>(n, 256));
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

LaszipVlr ParseLaszipVlr(const std::vector<uint8_t>& d) {
  if (d.size() < 34) {
    throw std::runtime_error("the LASzip VLR has " + std::to_string(d.size()) +
                             " bytes, fewer than its 34-byte header");
  }
  LaszipVlr v;
  v.compressor = Get<uint16_t>(d.data());
  const uint16_t coder = Get<uint16_t>(d.data() + 2);
  v.chunk_size = Get<uint32_t>(d.data() + 12);
  const uint16_t n = Get<uint16_t>(d.data() + 32);
  if (d.size() < 34 + 6u * n) throw std::runtime_error("the LASzip VLR's item list is truncated");
  for (uint16_t i = 0; i < n; ++i) {
    const uint8_t* p = d.data() + 34 + 6 * i;
    v.items.push_back({Get<uint16_t>(p), Get<uint16_t>(p + 2), Get<uint16_t>(p + 4)});
  }
  if (coder != 0) throw std::runtime_error("LASzip coder " + std::to_string(coder) + " is unknown");
  if (v.compressor == 1) {
    throw std::runtime_error(
        "LAZ without chunks (LASzip compressor 1, written before 2012) is not supported");
  }
  if (v.compressor != 2 && v.compressor != 3) {
    throw std::runtime_error("LASzip compressor " + std::to_string(v.compressor) + " is unknown");
  }
  if (const std::string why = WhyUnsupported(v.items); !why.empty()) throw std::runtime_error(why);
  if ((v.compressor == 3) != Layered(v.items)) {
    throw std::runtime_error("the LASzip VLR names compressor " + std::to_string(v.compressor) +
                             " for items it does not compress");
  }
  if (v.chunk_size == 0) throw std::runtime_error("the LASzip VLR gives a chunk size of 0");
  return v;
}

std::vector<uint8_t> LaszipVlrData(int pf, std::size_t extra, uint32_t chunk_size) {
  const std::vector<Item> items = ItemsFor(pf, extra);
  std::vector<uint8_t> d;
  Append<uint16_t>(d, Layered(items) ? 3 : 2);  // compressor
  Append<uint16_t>(d, 0);                       // arithmetic coder
  d.push_back(3);                               // the LASzip version this follows: 3.4 r3
  d.push_back(4);
  Append<uint16_t>(d, 3);
  Append<uint32_t>(d, 0);  // options
  Append<uint32_t>(d, chunk_size);
  Append<int64_t>(d, -1);  // no special EVLRs
  Append<int64_t>(d, -1);
  Append<uint16_t>(d, static_cast<uint16_t>(items.size()));
  for (const Item& it : items) {
    Append<uint16_t>(d, it.type);
    Append<uint16_t>(d, it.size);
    Append<uint16_t>(d, it.version);
  }
  return d;
}

std::vector<Chunk> ParseChunkTable(const uint8_t* t, std::size_t size, uint64_t first_chunk,
                                   uint64_t table_offset, uint32_t chunk_size,
                                   uint64_t point_count) {
  if (size < 8) throw std::runtime_error("the chunk table is truncated");
  if (Get<uint32_t>(t) != 0) {
    throw std::runtime_error("chunk table version " + std::to_string(Get<uint32_t>(t)) +
                             " is unknown");
  }
  const uint32_t count = Get<uint32_t>(t + 4);
  const bool variable = chunk_size == kVariableChunks;
  // Every entry costs the coder at least a bit: more entries than bits is a corrupt table.
  if (count > 8 * (size - 8) + 64) {
    throw std::runtime_error("the chunk table claims " + std::to_string(count) + " chunks in " +
                             std::to_string(size) + " bytes");
  }
  std::vector<Chunk> chunks(count);
  if (count) {
    Decoder d;
    IntegerCoder ic(true, 32, 2);
    try {
      d.Init(t + 8, size - 8);
      uint32_t last_points = 0, last_bytes = 0;
      for (uint32_t i = 0; i < count; ++i) {
        if (variable) {
          last_points =
              static_cast<uint32_t>(ic.Decompress(d, static_cast<int32_t>(last_points), 0));
        }
        last_bytes = static_cast<uint32_t>(ic.Decompress(d, static_cast<int32_t>(last_bytes), 1));
        chunks[i].points = variable ? last_points : chunk_size;
        chunks[i].bytes = last_bytes;
      }
    } catch (const Overrun&) {
      throw std::runtime_error("the chunk table ends before its " + std::to_string(count) +
                               " entries");
    }
  }
  uint64_t at = first_chunk, first = 0;
  for (uint32_t i = 0; i < count; ++i) {
    Chunk& c = chunks[i];
    c.offset = at;
    c.first = first;
    if (!variable && first + c.points > point_count) c.points = point_count - first;
    if (c.bytes == 0 || c.bytes > table_offset || at > table_offset - c.bytes) {
      throw std::runtime_error("chunk " + std::to_string(i + 1) + " of " + std::to_string(count) +
                               " (" + std::to_string(c.bytes) + " bytes at byte " +
                               std::to_string(at) + ") runs past the chunk table at byte " +
                               std::to_string(table_offset));
    }
    if (c.points == 0) {
      throw std::runtime_error("chunk " + std::to_string(i + 1) + " holds no points");
    }
    at += c.bytes;
    first += c.points;
  }
  if (first != point_count) {
    throw std::runtime_error("the chunk table covers " + std::to_string(first) +
                             " points, the header promises " + std::to_string(point_count));
  }
  return chunks;
}

std::vector<uint8_t> ChunkTableBytes(const std::vector<Chunk>& chunks, bool variable) {
  std::vector<uint8_t> out;
  Append<uint32_t>(out, 0);
  Append<uint32_t>(out, static_cast<uint32_t>(chunks.size()));
  if (chunks.empty()) return out;
  Encoder e;
  IntegerCoder ic(false, 32, 2);
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    if (variable) {
      ic.Compress(e, i ? static_cast<int32_t>(chunks[i - 1].points) : 0,
                  static_cast<int32_t>(chunks[i].points), 0);
    }
    ic.Compress(e, i ? static_cast<int32_t>(chunks[i - 1].bytes) : 0,
                static_cast<int32_t>(chunks[i].bytes), 1);
  }
  e.Done();
  out.insert(out.end(), e.bytes().begin(), e.bytes().end());
  return out;
}

}  // namespace lprnet::io::laz
