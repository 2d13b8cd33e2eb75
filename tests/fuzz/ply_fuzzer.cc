// Arbitrary bytes as a PLY file: read, or IoError; never a crash, a hang or a huge allocation
// (the element counts of a tiny header once spun forever).
#include "file_fuzzer.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    lprnet::io::ReadPly(lprnet::fuzz::AsFile(data, size, ".ply")).CheckConsistent();
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
