// Arbitrary bytes as a transform file (gt.txt, --transform): a rigid 4x4 or std::runtime_error.
#include <stdexcept>

#include "file_fuzzer.h"
#include "lprnet/sim/pairs.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    const Eigen::Matrix4d t = lprnet::sim::ReadTransform(lprnet::fuzz::AsFile(data, size, ".txt"));
    if (!t.allFinite()) __builtin_trap();  // a transform the reader returned must be usable
  } catch (const std::runtime_error&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
