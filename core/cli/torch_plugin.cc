#include "torch_plugin.h"

#include "../src/common/modules.h"
#include "cli_util.h"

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
  if (pipeline::IsLearnedVariant(method))
    return VariantModelsRoot() + "/" + pipeline::MethodName(method) + "/1";
  return DefaultModelDir();
}

}  // namespace lprnet::cli
