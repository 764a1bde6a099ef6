// Shared plumbing for the `rtdiff` command-line tool: exit codes, usage errors, progress bars.
//
// Exit codes: 0 success, 1 failure (bad file, I/O error, …), 2 usage error (a bad flag value or
// combination). A usage error is an absl::Status carrying the payload kUsagePayload.
//
// Thread-safety: ProgressBar is used from one thread.
#ifndef RTDIFF_CLIENT_CLI_CLI_SUPPORT_H_
#define RTDIFF_CLIENT_CLI_CLI_SUPPORT_H_

#include <chrono>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace rtdiff::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

// A usage error: INVALID_ARGUMENT naming the flag, e.g. UsageError("--steps", "must be > 0").
absl::Status UsageError(const std::string& flag, const std::string& what);
// Marks an existing status (e.g. an unknown env name) as a usage error.
absl::Status AsUsageError(absl::Status status);
bool IsUsageError(const absl::Status& status);

// `message` with the flag that sets each engine option it names ("option `overwrite`" gains
// "(--overwrite sets it)").
std::string WithFlagNames(absl::string_view message);
// Prints "rtdiff: <message>" (WithFlagNames) on stderr and returns the exit code for `status`.
int ReportAndExitCode(const absl::Status& status);

// Checks that `path` can be created: its directory exists and is writable. Fails (not a usage
// error) naming `flag` and the path.
[[nodiscard]] absl::Status CheckOutputPathWritable(const std::string& flag,
                                                   const std::string& path);

// A one-line progress bar on stderr, drawn only when stderr is a terminal.
class ProgressBar {
 public:
  ProgressBar(std::string label, int64_t total);
  // Redraws at most ~10 times a second; `extra` is appended (e.g. "loss 0.12").
  void Update(int64_t done, const std::string& extra = "");
  // Draws the final state (with the last `extra`) and ends the line.
  void Finish();

 private:
  void Draw(int64_t done, const std::string& extra);

  std::string label_;
  int64_t total_;
  int64_t last_done_ = 0;
  std::string last_extra_;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_CLI_SUPPORT_H_
