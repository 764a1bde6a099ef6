// `rtdiff train`: fits a diffusion model to a D4RL-format dataset and writes a checkpoint.
#ifndef RTDIFF_CLIENT_CLI_TRAIN_COMMAND_H_
#define RTDIFF_CLIENT_CLI_TRAIN_COMMAND_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Exit code after Ctrl-C: the partial checkpoint was saved (128 + SIGINT).
inline constexpr int kExitInterrupted = 130;

// Adds `train` to `app`; the command's exit code lands in *exit_code.
void RegisterTrainCommand(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_TRAIN_COMMAND_H_
