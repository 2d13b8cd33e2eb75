// Arbitrary bytes as a PCD file through the PCL module's reader (our header check, then PCL's
// parser): read, or IoError; never a crash inside PCL, a hang or a huge allocation.
#include "../../core/src/modules/pcl_impl.h"
#include "file_fuzzer.h"
#include "lprnet/io/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  try {
    lprnet::detail::ReadPcdWithPcl(lprnet::fuzz::AsFile(data, size, ".pcd")).CheckConsistent();
  } catch (const lprnet::io::IoError&) {
  }
  return 0;
}
