// `rtdiff bench service`: the service benchmarks of client/bench/service_benchmark.h from the
// command line — in-process synthesis against the same request through coordinator and
// workers, the streaming path, the capacity of one coordinator (--scale) and concurrent trainers
// (--load).
#ifndef RTDIFF_CLIENT_CLI_BENCH_SERVICE_COMMAND_H_
#define RTDIFF_CLIENT_CLI_BENCH_SERVICE_COMMAND_H_

#include <CLI/CLI.hpp>

namespace rtdiff::cli {

// Adds `service` to the `bench` command group; its exit code lands in *exit_code.
void RegisterServiceBenchCommand(CLI::App& bench, int* exit_code);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_BENCH_SERVICE_COMMAND_H_
