// Running the built `rtdiff` binary from a test, the way a user's shell does.
#ifndef RTDIFF_TESTS_SUPPORT_CLI_RUNNER_H_
#define RTDIFF_TESTS_SUPPORT_CLI_RUNNER_H_

#include <string>

namespace rtdiff::testing {

struct RunResult {
  int exit_code = -1;  // -1 when it did not exit normally
  std::string output;  // stdout and stderr, interleaved
};

// Runs `<build>/bin/rtdiff args` through the shell, with `env` (e.g. "PYTHONPATH=/x") prefixed.
RunResult RunRtdiff(const std::string& args, const std::string& env = "");

// The last non-empty line of `text` (where --json commands print their object).
std::string LastLine(const std::string& text);

}  // namespace rtdiff::testing

#endif  // RTDIFF_TESTS_SUPPORT_CLI_RUNNER_H_
