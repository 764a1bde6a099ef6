// `rtdiff env rollout` (and `rtdiff env list`).
#ifndef RTDIFF_CLIENT_CLI_ENV_COMMANDS_H_
#define RTDIFF_CLIENT_CLI_ENV_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds the `env` command group to `app`; the chosen command's exit code lands in *exit_code.
void RegisterEnvCommands(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_ENV_COMMANDS_H_
