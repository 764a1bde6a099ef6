// `rtdiff dataset generate` and `rtdiff dataset inspect`.
#ifndef RTDIFF_CLIENT_CLI_DATASET_COMMANDS_H_
#define RTDIFF_CLIENT_CLI_DATASET_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds the `dataset` command group to `app`; the chosen command's exit code lands in *exit_code.
void RegisterDatasetCommands(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_DATASET_COMMANDS_H_
