// Sub-commands of the `lprnet` CLI; each registers itself on the CLI11 app.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace lprnet::cli {

/// `info`, `convert` and `demo`.
void AddIoCommands(CLI::App& app);

/// `filter-ground`, `simulate`, `scene` and `metrics`.
void AddPrepCommands(CLI::App& app);

/// `train`, `embed` and `probe`.
void AddModelCommands(CLI::App& app);

/// `register`.
void AddRegisterCommand(CLI::App& app);

/// bench.
void AddBenchCommand(CLI::App& app);

}  // namespace lprnet::cli
