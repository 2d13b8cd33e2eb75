// Feeds arbitrary bytes to the LAZ path of the LAS reader (seeds: small LAZ files of every
// supported point format, several chunks each): it must read them or throw IoError, never
// crash, hang, leak or touch memory it does not own.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "lprnet/io/error.h"
#include "lprnet/io/las.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  lprnet::io::LasReadOptions options;
  options.resolve_crs = false;
  try {
    lprnet::io::LasReader reader(data, size, options);
    std::vector<uint8_t> records;
    lprnet::cloud::PointCloud chunk;
    // Alternate raw records and decoded points so both consumers see partial chunks.
    for (bool raw = true;; raw = !raw) {
      const std::size_t n = raw ? reader.ReadRecords(records, 300) : reader.ReadChunk(chunk, 211);
      if (n == 0) break;
      if (!raw) chunk.CheckConsistent();
    }
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
