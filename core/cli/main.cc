// `lprnet`: the local command-line front end to core. Errors end as one line on stderr and a
// non-zero exit code, which scripts rely on.
#include <cstdio>
#include <exception>

#include "cli_util.h"
#include "commands.h"
#include "torch_plugin.h"

int main(int argc, char** argv) {
  try {
    // The network's commands run in the model runtime, loaded only for them.
    if (argc > 1 && lprnet::cli::IsModelCommand(argv[1]))
      return lprnet::cli::Torch().run_model_command(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lprnet: error: %s\n", e.what());
    return 1;
  }
  CLI::App app{"lprnet: register airborne LiDAR and photogrammetric point clouds"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "lprnet 0.1.0");
  lprnet::cli::AddIoCommands(app);
  lprnet::cli::AddPrepCommands(app);
  // Listed for --help; `lprnet train ...` never reaches this parser.
  app.add_subcommand("train", "Train a model self-supervised (lprnet train --help)");
  app.add_subcommand("embed", "Registration feature of a file's central block");
  app.add_subcommand("probe", "Feature mismatch of two views against pose offsets");
  lprnet::cli::AddRegisterCommand(app);
  lprnet::cli::AddBenchCommand(app);
  return lprnet::cli::RunApp(app, argc, argv);
}
