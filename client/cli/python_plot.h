// Running the Python scripts shipped with the binary (the matplotlib scripts behind `--plot`,
// bench helpers) with Debian's /usr/bin/python3.
//
// A script is found at <bin>/../share/rtdiff/<name> next to the running binary (CMake copies it
// there), unless the environment variable `override_env` names another file. It is run as
// `/usr/bin/python3 SCRIPT INPUT PNG.tmp`; exit code 3 means matplotlib is missing. The PNG is
// checked (signature) and renamed over `png_path` only when complete, so a failed plot leaves no
// file. Errors start with "--plot:" and say what to install or set.
//
// Thread-safety: spawns a process and waits for it; callable from any thread.
#ifndef RTDIFF_CLIENT_CLI_PYTHON_PLOT_H_
#define RTDIFF_CLIENT_CLI_PYTHON_PLOT_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rtdiff::cli {

// The script `name` at <bin>/../share/rtdiff/, or the file the environment variable
// `override_env` names. FAILED_PRECONDITION starting with `flag` when there is none.
[[nodiscard]] absl::StatusOr<std::string> FindSharedScript(const std::string& name,
                                                           const std::string& override_env,
                                                           const std::string& flag);

[[nodiscard]] absl::Status RunPlotScript(const std::string& script_name,
                                         const std::string& override_env,
                                         const std::string& input_path,
                                         const std::string& png_path);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_PYTHON_PLOT_H_
