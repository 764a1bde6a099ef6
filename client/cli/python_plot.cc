#include "client/cli/python_plot.h"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

extern char** environ;

namespace rtdiff::cli {
namespace {

namespace fs = std::filesystem;

constexpr char kPython[] = "/usr/bin/python3";
// The plot scripts exit with this code when matplotlib cannot be imported.
constexpr int kExitNoMatplotlib = 3;

bool HasPngSignature(const std::string& path) {
  static constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::ifstream in(path, std::ios::binary);
  char head[8] = {};
  if (!in.read(head, sizeof(head))) return false;
  return std::memcmp(head, kSignature, sizeof(head)) == 0;
}

absl::Status RunScript(const std::string& script, const std::string& input_path,
                       const std::string& png_path) {
  std::fflush(stdout);
  std::fflush(stderr);
  std::vector<std::string> args = {kPython, script, input_path, png_path};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, kPython, nullptr, nullptr, argv.data(), environ);
  if (spawned != 0) {
    return absl::FailedPreconditionError(absl::StrCat("--plot: cannot run ", kPython, ": ",
                                                      std::strerror(spawned),
                                                      " (install Debian's python3-matplotlib)"));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      return absl::InternalError(absl::StrCat("--plot: waitpid: ", std::strerror(errno)));
    }
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == kExitNoMatplotlib) {
    return absl::FailedPreconditionError(
        absl::StrCat("--plot: matplotlib is not available to ", kPython,
                     " (install Debian's python3-matplotlib); no plot written"));
  }
  if (code != 0) {
    return absl::InternalError(
        absl::StrCat("--plot: ", script, " failed (", WIFEXITED(status) ? "exit " : "signal ",
                     WIFEXITED(status) ? code : WTERMSIG(status), "); no plot written"));
  }
  if (!HasPngSignature(png_path)) {
    return absl::InternalError(
        absl::StrCat("--plot: ", script, " did not write a PNG; no plot written"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::string> FindSharedScript(const std::string& name,
                                             const std::string& override_env,
                                             const std::string& flag) {
  std::error_code ec;
  if (const char* override_path = std::getenv(override_env.c_str());
      override_path != nullptr && *override_path != '\0') {
    if (!fs::is_regular_file(override_path, ec)) {
      return absl::FailedPreconditionError(
          absl::StrCat(flag, ": ", override_env, "=", override_path, ": no such file"));
    }
    return std::string(override_path);
  }
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  const fs::path script = exe.parent_path().parent_path() / "share" / "rtdiff" / name;
  if (ec || !fs::is_regular_file(script, ec)) {
    return absl::FailedPreconditionError(absl::StrCat(flag, ": the script was not found at ",
                                                      script.string(), " (set ", override_env,
                                                      " to its source file)"));
  }
  return script.string();
}

absl::Status RunPlotScript(const std::string& script_name, const std::string& override_env,
                           const std::string& input_path, const std::string& png_path) {
  absl::StatusOr<std::string> script = FindSharedScript(script_name, override_env, "--plot");
  if (!script.ok()) return script.status();
  const std::string temp_png = absl::StrCat(png_path, ".tmp.", ::getpid(), ".png");
  absl::Status status = RunScript(*script, input_path, temp_png);
  std::error_code ec;
  if (status.ok()) {
    fs::rename(temp_png, png_path, ec);
    if (ec) {
      status = absl::InternalError(
          absl::StrCat("--plot: cannot rename ", temp_png, " to ", png_path, ": ", ec.message()));
    }
  }
  if (!status.ok()) fs::remove(temp_png, ec);
  return status;
}

}  // namespace rtdiff::cli
