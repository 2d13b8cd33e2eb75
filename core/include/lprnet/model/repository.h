// Model repositories on disk, <root>/<name>/<version>/: which version is the latest. Torch-free,
// so the CLI and the server pick versions without loading the network.
#pragma once

#include <string>

namespace lprnet::model {

/// Version order: numeric versions compare as numbers ("10" after "9"), others as text.
bool VersionLess(const std::string& a, const std::string& b);

/// The highest version under `name_dir` holding a config.json; "" when it has none.
std::string LatestVersion(const std::string& name_dir);

}  // namespace lprnet::model
