// `lprnet`: the local command-line front end to core. Errors end as one line on stderr and a
// non-zero exit code, which scripts rely on.
#include <cstdio>
#include <exception>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"lprnet: register airborne LiDAR and photogrammetric point clouds"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "lprnet 0.1.0");
  lprnet::cli::AddIoCommands(app);
  lprnet::cli::AddPrepCommands(app);
  lprnet::cli::AddModelCommands(app);
  lprnet::cli::AddRegisterCommand(app);
  lprnet::cli::AddBenchCommand(app);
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
