// Arbitrary bytes as a PCD file (lprnet's own reader; PCL's crashed on three kinds of tiny
// files this found): read, or IoError; never a crash, a hang or a huge allocation.
#include "file_fuzzer.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    lprnet::io::ReadPcd(lprnet::fuzz::AsFile(data, size, ".pcd")).CheckConsistent();
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
