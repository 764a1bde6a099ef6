// `rtdiff agent train`: trains a TD3+BC or IQL agent on a dataset plus synthetic transitions
// (a file or a live stream from a coordinator) and evaluates it on Maze2D (agent_training.h).
//
//   rtdiff agent train --algo td3bc|iql --data F.hdf5 [--synthetic aug.hdf5 |
//                      --server HOST:PORT --model NAME --num-transitions M --synthesis-seed S]
//                      [--synthetic-ratio 0.25] --steps N --eval-every K --eval-episodes E
//                      --seed S --out RUN_DIR [--plot] [--json]
//
// Draws a progress bar (updates/s, last score, ETA) on a terminal; prints a summary; with --json
// the last line is one JSON object (final_score, best_score, updates_per_s, …, the report.json
// contents). Exit codes as cli_support.h; Ctrl-C stops after the current update, evaluates,
// writes the report and exits 130.
#ifndef RTDIFF_CLIENT_CLI_AGENT_COMMANDS_H_
#define RTDIFF_CLIENT_CLI_AGENT_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

void RegisterAgentCommands(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_AGENT_COMMANDS_H_
