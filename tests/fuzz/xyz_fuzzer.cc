// Arbitrary bytes as an XYZ / CSV text file: read, or IoError; never a crash or a hang.
#include "file_fuzzer.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    lprnet::io::ReadXyz(lprnet::fuzz::AsFile(data, size, ".xyz")).CheckConsistent();
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
