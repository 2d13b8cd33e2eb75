// The torch half of the CLI: the module lprnet-torch.so, loaded on first use (as the PCL and GDAL
// modules, src/common/modules.h), so commands that need no network start without libtorch.
#pragma once

#include <memory>
#include <string>

#include "lprnet/pipeline/register.h"
#include "lprnet/solve/learned.h"

namespace lprnet::cli {

/// What the module offers; one instance, built with the same compiler as the binary.
struct TorchPlugin {
  /// Runs `lprnet train|embed|probe ...` (argv as main got it); returns the exit code.
  int (*run_model_command)(int argc, char** argv);
  /// A model directory as a learned solver; throws std::runtime_error with the reason.
  std::shared_ptr<const solve::LearnedSolver> (*load_solver)(const std::string& dir);
};

/// The commands that live in the module.
bool IsModelCommand(const std::string& name);
/// The module, loaded on first call; throws std::runtime_error naming the file when it cannot be.
const TorchPlugin& Torch();
/// The learned solver of a model directory (loads the module).
std::shared_ptr<const solve::LearnedSolver> LoadLearnedSolver(const std::string& dir);
/// The model a learned method runs with unless one is named: the embedded model, or for fmr /
/// pointnetlk the shipped shared-MLP model of that name.
std::string ModelDirFor(pipeline::Method method, const std::string& named = "");

}  // namespace lprnet::cli

/// The module's one exported symbol.
extern "C" const lprnet::cli::TorchPlugin* lprnet_torch_plugin_v1();
