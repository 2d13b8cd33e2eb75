// The model runtime module: `train`, `embed` and `probe`, and model directories as learned
// solvers, for the torch-free `lprnet` binary to load when a command needs the network.
#include "cli_util.h"
#include "commands.h"
#include "lprnet/model/model.h"
#include "lprnet/solve/iclk.h"
#include "torch_plugin.h"

namespace {

int RunModelCommand(int argc, char** argv) {
  CLI::App app{"lprnet: register airborne LiDAR and photogrammetric point clouds"};
  app.require_subcommand(1);
  lprnet::cli::AddModelCommands(app);
  return lprnet::cli::RunApp(app, argc, argv);
}

std::shared_ptr<const lprnet::solve::LearnedSolver> LoadSolver(const std::string& dir) {
  return lprnet::solve::MakeLearnedSolver(lprnet::model::Model::Load(dir));
}

}  // namespace

extern "C" __attribute__((visibility("default"))) const lprnet::cli::TorchPlugin*
lprnet_torch_plugin_v1() {
  static const lprnet::cli::TorchPlugin plugin{&RunModelCommand, &LoadSolver};
  return &plugin;
}
