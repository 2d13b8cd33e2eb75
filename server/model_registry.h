// The versioned model repository (<root>/<name>/<version>/) with resident weights. A request
// holds a shared_ptr to the model it started with, so swapping the default is atomic and never
// pulls weights from under a running registration.
#pragma once

#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "lprnet/model/model.h"
#include "lprnet/model/repository.h"
#include "lprnet/solve/learned.h"

namespace lprnet::server {

/// A loaded model and where it came from.
struct LoadedModel {
  std::string name, version, dir;
  model::Model model;
  std::shared_ptr<const solve::LearnedSolver> solver;  ///< The same weights, for Register.
};

/// One version on disk.
struct ModelEntry {
  std::string name, version, dir;
  bool embedded = false;  ///< The model shipped with the binary (not in the root).
};

/// Thrown for a model that does not exist or does not load.
struct ModelNotFound : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

class ModelRegistry {
 public:
  /// root may be empty (then only the embedded model exists); max_resident bounds the cache.
  ModelRegistry(std::string root, std::string embedded_dir, std::size_t max_resident = 4);
  /// Loads the default: <root>/DEFAULT ("name/version") if present, else the embedded model.
  void LoadDefault();
  /// Re-reads <root>/DEFAULT and swaps to it when another process (a trainer replica sharing
  /// the repository) changed it; returns true on a swap. A failed load keeps the old default.
  bool RefreshDefault();
  /// "" (the default), "name" (its highest version) or "name/version".
  std::shared_ptr<const LoadedModel> Resolve(const std::string& spec);
  /// Loads name/version (highest when version is empty) and makes it the default; on failure
  /// the old default keeps serving.
  std::shared_ptr<const LoadedModel> SetDefault(const std::string& name,
                                                const std::string& version);
  std::shared_ptr<const LoadedModel> Default() const;
  /// Every version on disk (and the embedded one), sorted by name then version.
  std::vector<ModelEntry> List() const;
  /// Removes the temp and swap folders an interrupted Model::Save or DEFAULT write left (a
  /// version renamed aside is put back); run by the one server that trains on the root.
  void RemoveLeftovers() const;
  /// Whether name/version is resident now.
  bool Resident(const std::string& name, const std::string& version) const;
  /// The next free numeric version of a model name ("1" for a new name).
  std::string NextVersion(const std::string& name) const;
  const std::string& root() const { return root_; }

 private:
  std::string DefaultSpec() const;  // what <root>/DEFAULT says ("" if nothing)
  ModelEntry Find(const std::string& name, const std::string& version) const;
  std::shared_ptr<const LoadedModel> Load(const ModelEntry& entry);

  std::string root_, embedded_dir_;
  std::size_t max_resident_;
  mutable std::mutex mutex_;
  std::shared_ptr<const LoadedModel> default_;
  std::list<std::shared_ptr<const LoadedModel>> resident_;  // most recently used first
};

using model::VersionLess;

}  // namespace lprnet::server
