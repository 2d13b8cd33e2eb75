#include "modules.h"

#include <dlfcn.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace lprnet::detail {
namespace {

namespace fs = std::filesystem;

std::vector<fs::path> SearchPath() {
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("LPRNET_MODULE_DIR"); env && *env) dirs.emplace_back(env);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    dirs.push_back(exe.parent_path());
    dirs.push_back(exe.parent_path() / ".." / "lib" / "lprnet");
  }
  dirs.emplace_back(LPRNET_BUILD_MODULE_DIR);
  return dirs;
}

}  // namespace

void* ModuleSymbol(const std::string& name, const char* symbol) {
  static std::mutex mutex;
  static std::map<std::string, void*> handles;
  std::lock_guard<std::mutex> lock(mutex);
  void*& handle = handles[name];
  const std::string file = "lprnet-" + name + ".so";
  if (!handle) {
    std::string tried;
    for (const fs::path& dir : SearchPath()) {
      const fs::path path = dir / file;
      std::error_code ec;
      if (!fs::exists(path, ec)) continue;
      handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (handle) break;
      tried += std::string(tried.empty() ? "" : "; ") + dlerror();
    }
    if (!handle) {
      throw std::runtime_error("cannot load " + file +
                               (tried.empty() ? " (not found beside the executable, in "
                                                "../lib/lprnet or $LPRNET_MODULE_DIR)"
                                              : ": " + tried));
    }
  }
  void* entry = dlsym(handle, symbol);
  if (!entry) throw std::runtime_error(file + " lacks " + symbol + " (a module of another build?)");
  return entry;
}

const PclModule& Pcl() {
  static const PclModule* m =
      reinterpret_cast<const PclModule* (*)()>(ModuleSymbol("pcl", "lprnet_pcl_module_v1"))();
  return *m;
}

const GdalModule& Gdal() {
  static const GdalModule* m =
      reinterpret_cast<const GdalModule* (*)()>(ModuleSymbol("gdal", "lprnet_gdal_module_v1"))();
  return *m;
}

}  // namespace lprnet::detail
