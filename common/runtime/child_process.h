// ChildProcess: a program started by this one (fork + execv), its stdout on a pipe read line by
// line, its stderr in a file. The destructor kills (SIGKILL) and reaps it if it still runs, so a
// failing test or an interrupted benchmark never leaves processes behind. Used by
// `rtdiff bench service` and the end-to-end tests.
//
// Thread-safety: one thread per ChildProcess.
#ifndef RTDIFF_COMMON_RUNTIME_CHILD_PROCESS_H_
#define RTDIFF_COMMON_RUNTIME_CHILD_PROCESS_H_

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace rtdiff {

class ChildProcess {
 public:
  // Starts `binary` with `args`; stderr goes to `stderr_path` (truncated).
  ChildProcess(const std::string& binary, const std::vector<std::string>& args,
               const std::string& stderr_path);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // The next stdout line, waiting up to `timeout`; "" on timeout or end of file.
  std::string ReadLine(std::chrono::milliseconds timeout);
  // Reads lines until one starts with `prefix` (returned) or `timeout` passes ("").
  std::string ReadLineStartingWith(const std::string& prefix, std::chrono::milliseconds timeout);

  // The exit code, waiting up to `timeout`; -1 while it still runs, 128 + n when killed by signal
  // n.
  int Wait(std::chrono::milliseconds timeout);
  void Signal(int sig);
  pid_t pid() const { return pid_; }
  bool running();
  // Resident set size from /proc/<pid>/status, in bytes; -1 when unreadable.
  int64_t ResidentBytes() const;
  // CPU time (user + system) the process has used so far, in seconds; -1 when unreadable.
  double CpuSeconds() const;
  // Everything the process wrote to stderr so far.
  std::string Stderr() const;

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  int exit_code_ = -1;
  std::string stderr_path_;
  std::string buffer_;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_RUNTIME_CHILD_PROCESS_H_
