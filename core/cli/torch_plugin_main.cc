// The model runtime module: `train`, `embed` and `probe`, and model directories as learned
// solvers, for the torch-free `lprnet` binary to load when a command needs the network.
#include <cstdio>
#include <exception>

#include "commands.h"
#include "lprnet/model/model.h"
#include "lprnet/solve/iclk.h"
#include "torch_plugin.h"

namespace {

int RunModelCommand(int argc, char** argv) {
  CLI::App app{"lprnet: register airborne LiDAR and photogrammetric point clouds"};
  app.require_subcommand(1);
  lprnet::cli::AddModelCommands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lprnet: error: %s\n", e.what());
    return 1;
  }
  return 0;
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
