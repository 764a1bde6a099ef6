// `rtdiff synthesize`: generates exactly N synthetic transitions from a checkpoint and writes them
// in the D4RL layout, with per-trajectory metadata in the `trajectories/` group.
#ifndef RTDIFF_CLIENT_CLI_SYNTHESIZE_COMMAND_H_
#define RTDIFF_CLIENT_CLI_SYNTHESIZE_COMMAND_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds `synthesize` to `app`; the command's exit code lands in *exit_code.
void RegisterSynthesizeCommand(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_SYNTHESIZE_COMMAND_H_
