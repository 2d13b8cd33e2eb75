// Protobuf bytes from a client as the chunk-stream assembler sees them: a cloud header (its CRS,
// units and counts) followed by a valid chunk, or arbitrary chunks for a plain header. Each
// either assembles a consistent cloud or is refused with a reason; never a crash or a huge
// allocation.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>

#include <google/protobuf/stubs/logging.h>

#include "lprnet/wire/wire.h"

namespace {

lprnet::v1::PointChunk ValidChunk() {
  lprnet::v1::PointChunk c;
  c.set_role(lprnet::v1::ROLE_SOURCE);
  c.set_origin_x(600000);
  c.set_origin_y(5000000);
  const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0.5f};
  c.set_xyz(std::string(reinterpret_cast<const char*>(xyz), sizeof xyz));
  return c;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);  // invalid UTF-8
  (void)quiet;
  if (size < 1) return 0;
  const bool header_first = data[0] & 1;
  lprnet::v1::CloudHeader header;
  header.set_role(lprnet::v1::ROLE_SOURCE);
  lprnet::v1::PointChunk chunk;
  try {
    if (header_first) {
      if (!header.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
      header.set_role(lprnet::v1::ROLE_SOURCE);
      lprnet::wire::CloudAssembler a(header, 100000);
      if (a.Add(ValidChunk()).empty() && a.Finish().empty()) a.Take().CheckConsistent();
    } else {
      if (!chunk.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
      lprnet::wire::CloudAssembler a(header, 100000);
      if (a.Add(chunk).empty()) {
        chunk.set_sequence(chunk.sequence() + 1);
        (void)a.Add(chunk);
      }
      if (a.Finish().empty()) a.Take().CheckConsistent();
    }
  } catch (const std::invalid_argument&) {  // a header's CRS or units refused
  }
  return 0;
}
