// lprnet-pcl.so: PCD files through PCL's reader and writer, and the PCL-based baselines.
#include "../common/modules.h"
#include "pcl_impl.h"

extern "C" __attribute__((visibility("default"))) const lprnet::detail::PclModule*
lprnet_pcl_module_v1() {
  static const lprnet::detail::PclModule m{&lprnet::detail::WritePcdWithPcl,
                                           &lprnet::detail::RunBaselineWithPcl};
  return &m;
}
