#include "model_registry.h"

#include "lprnet/io/atomic_file.h"
#include "lprnet/solve/iclk.h"

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <spdlog/spdlog.h>

namespace lprnet::server {
namespace fs = std::filesystem;

namespace {

// The embedded model is named by its folder: <...>/<name>/<version>.
ModelEntry EmbeddedEntry(const std::string& dir) {
  const fs::path p = fs::path(dir).lexically_normal();
  const fs::path leaf = p.filename().empty() ? p.parent_path() : p;
  return {leaf.parent_path().filename().string(), leaf.filename().string(), leaf.string(), true};
}

}  // namespace

ModelRegistry::ModelRegistry(std::string root, std::string embedded_dir, std::size_t max_resident)
    : root_(std::move(root)),
      embedded_dir_(std::move(embedded_dir)),
      max_resident_(std::max<std::size_t>(1, max_resident)) {}

namespace {

// A folder or file of an unfinished write ("<name>.tmp-<pid>", "<name>.old-<pid>").
bool IsLeftover(const std::string& name) {
  return name.find(".tmp-") != std::string::npos || name.find(".old-") != std::string::npos;
}

}  // namespace

void ModelRegistry::RemoveLeftovers() const {
  if (root_.empty() || !fs::is_directory(root_)) return;
  std::error_code ec;
  for (const auto& n : fs::directory_iterator(root_)) {
    const std::string top = n.path().filename().string();
    if (IsLeftover(top)) fs::remove_all(n.path(), ec);  // a DEFAULT being written
    if (!n.is_directory() || top.front() == '.') continue;
    for (const auto& v : fs::directory_iterator(n.path())) {
      const std::string name = v.path().filename().string();
      const auto at = name.find(".old-");
      if (at != std::string::npos && !fs::exists(n.path() / name.substr(0, at))) {
        // Killed between the two renames of Model::Save: the previous version goes back.
        fs::rename(v.path(), n.path() / name.substr(0, at), ec);
        spdlog::warn("restored model {}/{} from an interrupted save", top, name.substr(0, at));
      } else if (IsLeftover(name)) {
        fs::remove_all(v.path(), ec);
        spdlog::warn("removed {}/{}, left by an interrupted save", top, name);
      }
    }
  }
}

std::vector<ModelEntry> ModelRegistry::List() const {
  std::vector<ModelEntry> out;
  if (!root_.empty() && fs::is_directory(root_)) {
    for (const auto& n : fs::directory_iterator(root_)) {
      if (!n.is_directory() || n.path().filename().string().front() == '.') continue;
      for (const auto& v : fs::directory_iterator(n.path())) {
        if (v.is_directory() && !IsLeftover(v.path().filename().string()) &&
            fs::exists(v.path() / "config.json") && fs::exists(v.path() / "weights.pt")) {
          out.push_back({n.path().filename().string(), v.path().filename().string(),
                         v.path().string(), false});
        }
      }
    }
  }
  if (!embedded_dir_.empty()) {
    // The models shipped with the binary: the embedded default and its siblings (fmr,
    // pointnetlk), unless the repository has the same name and version.
    std::vector<ModelEntry> shipped = {EmbeddedEntry(embedded_dir_)};
    const fs::path base = fs::path(shipped[0].dir).parent_path().parent_path();
    std::error_code ec;
    for (const auto& n : fs::directory_iterator(base, ec)) {
      if (!n.is_directory()) continue;
      for (const auto& v : fs::directory_iterator(n.path(), ec)) {
        if (v.is_directory() && fs::exists(v.path() / "weights.pt") &&
            v.path().lexically_normal() != fs::path(shipped[0].dir)) {
          shipped.push_back({n.path().filename().string(), v.path().filename().string(),
                             v.path().string(), true});
        }
      }
    }
    for (const auto& e : shipped) {
      const bool shadowed = std::any_of(out.begin(), out.end(), [&](const ModelEntry& m) {
        return m.name == e.name && m.version == e.version;
      });
      if (!shadowed) out.push_back(e);
    }
  }
  std::sort(out.begin(), out.end(), [](const ModelEntry& a, const ModelEntry& b) {
    return a.name != b.name ? a.name < b.name : VersionLess(a.version, b.version);
  });
  return out;
}

ModelEntry ModelRegistry::Find(const std::string& name, const std::string& version) const {
  const std::vector<ModelEntry> all = List();
  const ModelEntry* best = nullptr;
  for (const auto& e : all) {
    if (e.name != name) continue;
    if (version.empty() ? (!best || VersionLess(best->version, e.version)) : e.version == version)
      best = &e;
  }
  if (!best) {
    throw ModelNotFound("unknown model '" + name + (version.empty() ? "" : "/" + version) + "'");
  }
  return *best;
}

std::shared_ptr<const LoadedModel> ModelRegistry::Load(const ModelEntry& entry) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = resident_.begin(); it != resident_.end(); ++it) {
      if ((*it)->dir == entry.dir) {
        resident_.splice(resident_.begin(), resident_, it);
        return resident_.front();
      }
    }
  }
  // Loading takes a while; other requests keep being served meanwhile.
  std::shared_ptr<const LoadedModel> loaded;
  try {
    model::Model m = model::Model::Load(entry.dir);
    loaded = std::make_shared<const LoadedModel>(
        LoadedModel{entry.name, entry.version, entry.dir, m, solve::MakeLearnedSolver(m)});
  } catch (const std::exception& e) {
    throw ModelNotFound("model '" + entry.name + "/" + entry.version +
                        "' does not load: " + e.what());
  }
  std::lock_guard<std::mutex> lock(mutex_);
  resident_.push_front(loaded);
  while (resident_.size() > max_resident_) resident_.pop_back();  // in-flight users keep theirs
  return loaded;
}

std::string ModelRegistry::DefaultSpec() const {
  std::string spec;
  if (!root_.empty()) std::ifstream(fs::path(root_) / "DEFAULT") >> spec;
  return spec;
}

bool ModelRegistry::RefreshDefault() {
  const std::string spec = DefaultSpec();
  const auto current = Default();
  if (spec.empty() || (current && spec == current->name + "/" + current->version)) return false;
  try {
    LoadDefault();
  } catch (const std::exception&) {
    return false;  // a half-copied version elsewhere: keep serving the old one, retry later
  }
  return true;
}

void ModelRegistry::LoadDefault() {
  std::string name, version;
  if (const std::string spec = DefaultSpec(); !spec.empty()) {
    const auto slash = spec.find('/');
    name = spec.substr(0, slash);
    if (slash != std::string::npos) version = spec.substr(slash + 1);
  }
  if (name.empty()) {
    if (embedded_dir_.empty())
      throw ModelNotFound("no default model: give --model-root or an embedded model");
    const ModelEntry e = EmbeddedEntry(embedded_dir_);
    name = e.name;
    version = e.version;
  }
  auto loaded = Load(Find(name, version));
  std::lock_guard<std::mutex> lock(mutex_);
  default_ = std::move(loaded);
}

std::shared_ptr<const LoadedModel> ModelRegistry::Default() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return default_;
}

std::shared_ptr<const LoadedModel> ModelRegistry::Resolve(const std::string& spec) {
  if (spec.empty()) {
    auto d = Default();
    if (!d) throw ModelNotFound("no default model is loaded");
    return d;
  }
  const auto slash = spec.find('/');
  return Load(Find(spec.substr(0, slash),
                   slash == std::string::npos ? std::string() : spec.substr(slash + 1)));
}

std::shared_ptr<const LoadedModel> ModelRegistry::SetDefault(const std::string& name,
                                                             const std::string& version) {
  auto loaded = Load(Find(name, version));
  if (!root_.empty()) {
    fs::create_directories(root_);
    io::WriteFileAtomically((fs::path(root_) / "DEFAULT").string(),
                            loaded->name + "/" + loaded->version + "\n");
  }
  std::lock_guard<std::mutex> lock(mutex_);
  default_ = loaded;
  return loaded;
}

bool ModelRegistry::Resident(const std::string& name, const std::string& version) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return std::any_of(resident_.begin(), resident_.end(),
                     [&](const auto& m) { return m->name == name && m->version == version; }) ||
         (default_ && default_->name == name && default_->version == version);
}

std::string ModelRegistry::NextVersion(const std::string& name) const {
  long highest = 0;
  for (const auto& e : List()) {
    if (e.name == name && !e.version.empty() &&
        std::all_of(e.version.begin(), e.version.end(), ::isdigit)) {
      highest = std::max(highest, std::stol(e.version));
    }
  }
  return std::to_string(highest + 1);
}

}  // namespace lprnet::server
