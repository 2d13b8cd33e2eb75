#include "torch_plugin.h"

#include <stdexcept>

#include "../src/common/modules.h"
#include "cli_util.h"
#include "lprnet/model/repository.h"

namespace lprnet::cli {
bool IsModelCommand(const std::string& name) {
  return name == "train" || name == "embed" || name == "probe";
}

const TorchPlugin& Torch() {
  static const TorchPlugin* plugin = reinterpret_cast<const TorchPlugin* (*)()>(
      detail::ModuleSymbol("torch", "lprnet_torch_plugin_v1"))();
  return *plugin;
}

std::shared_ptr<const solve::LearnedSolver> LoadLearnedSolver(const std::string& dir) {
  return Torch().load_solver(dir);
}

std::string ModelDirFor(pipeline::Method method, const std::string& named) {
  if (!named.empty()) return named;
  if (pipeline::IsLearnedVariant(method)) {
    // The newest shipped version, as the server resolves the method's name.
    const std::string dir = VariantModelsRoot() + "/" + pipeline::MethodName(method);
    const std::string version = model::LatestVersion(dir);
    if (version.empty()) throw std::runtime_error("no model of '" + dir + "' is shipped");
    return dir + "/" + version;
  }
  return DefaultModelDir();
}

}  // namespace lprnet::cli
