#include "lprnet/model/repository.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

namespace lprnet::model {
namespace fs = std::filesystem;

bool VersionLess(const std::string& a, const std::string& b) {
  const auto numeric = [](const std::string& s) {
    return !s.empty() &&
           std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
  };
  if (numeric(a) && numeric(b)) return a.size() != b.size() ? a.size() < b.size() : a < b;
  return a < b;
}

std::string LatestVersion(const std::string& name_dir) {
  std::string best;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(name_dir, ec)) {
    const std::string v = e.path().filename().string();
    if (e.is_directory(ec) && fs::exists(e.path() / "config.json", ec) &&
        (best.empty() || VersionLess(best, v))) {
      best = v;
    }
  }
  return best;
}

}  // namespace lprnet::model
