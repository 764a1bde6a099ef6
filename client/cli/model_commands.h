// `rtdiff model inspect DIR [--json]`: verifies a checkpoint directory (every file's size and
// sha256, the manifest's schema and dims, the weights' tensor shapes) and describes it.
//
// Output: a human-readable summary, or with --json the manifest as stored, on one line (the last
// line). A bad checkpoint exits 1 with one line naming the file and what mismatched.
#ifndef RTDIFF_CLIENT_CLI_MODEL_COMMANDS_H_
#define RTDIFF_CLIENT_CLI_MODEL_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds the `model` command group to `app`; the chosen command's exit code lands in *exit_code.
void RegisterModelCommands(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_MODEL_COMMANDS_H_
