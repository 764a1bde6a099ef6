// `rtdiff bench sampler`: the sampler benchmark of client/bench/sampler_benchmark.h from the
// command line.
//
//   rtdiff bench sampler [--width W] [--depth D] [--batch B] [--horizon H] [--steps K]
//                        [--repeats R] [--threads T] [--torch-threads N] [--formulations]
//                        [--training] [--json]
//
// Prints a table; with --json, also one JSON object on the last line (gflops, mm_gflops,
// roof_ratio, trajectories_per_s, …). A size of 0 or less is a usage error (exit 2) naming the
// flag; a failure to build or run the model exits 1.
#ifndef RTDIFF_CLIENT_CLI_BENCH_COMMANDS_H_
#define RTDIFF_CLIENT_CLI_BENCH_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds the `bench` command group to `app`; the chosen command's exit code lands in *exit_code.
void RegisterBenchCommands(CLI::App& app, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_BENCH_COMMANDS_H_
