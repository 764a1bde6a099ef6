#include "client/cli/cli_support.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/synthesis_flags.h"

namespace rtdiff::cli {
namespace {

constexpr char kUsagePayload[] = "rtdiff.dev/usage-error";

std::string FormatDuration(double seconds) {
  if (!(seconds >= 0) || seconds > 359999) return "--:--";
  const int s = static_cast<int>(seconds + 0.5);
  if (s >= 3600) return absl::StrFormat("%d:%02d:%02d", s / 3600, (s / 60) % 60, s % 60);
  return absl::StrFormat("%02d:%02d", s / 60, s % 60);
}

}  // namespace

absl::Status UsageError(const std::string& flag, const std::string& what) {
  return AsUsageError(absl::InvalidArgumentError(absl::StrCat(flag, ": ", what)));
}

absl::Status AsUsageError(absl::Status status) {
  status.SetPayload(kUsagePayload, absl::Cord("1"));
  return status;
}

bool IsUsageError(const absl::Status& status) {
  return status.GetPayload(kUsagePayload).has_value();
}

std::string WithFlagNames(absl::string_view message) {
  // The engine names its options ("option `ood_truncation`"); at this edge the user needs the
  // flag that sets each: the synthesis options' from their table, `overwrite`'s here.
  std::string out(message);
  for (absl::string_view rest = message; !rest.empty();) {
    const size_t at = rest.find("option `");
    if (at == absl::string_view::npos) break;
    rest.remove_prefix(at + 8);
    const absl::string_view name = rest.substr(0, rest.find('`'));
    const std::string note =
        name == "overwrite" ? "--overwrite sets it" : SynthesisOptionFlagNote(name);
    if (!note.empty() && !absl::StrContains(out, note)) absl::StrAppend(&out, " (", note, ")");
  }
  return out;
}

int ReportAndExitCode(const absl::Status& status) {
  if (status.ok()) return kExitOk;
  std::fprintf(stderr, "rtdiff: %s\n", WithFlagNames(status.message()).c_str());
  return IsUsageError(status) ? kExitUsage : kExitFailure;
}

absl::Status CheckOutputPathWritable(const std::string& flag, const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty()) return UsageError(flag, "an output path is required");
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(flag, ": '", path, "' is a directory, expected a file path"));
  }
  fs::path dir = fs::path(path).parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir, ec)) {
    return absl::FailedPreconditionError(absl::StrCat(
        flag, ": cannot write '", path, "': directory '", dir.string(), "' does not exist"));
  }
  if (access(dir.c_str(), W_OK) != 0) {
    return absl::PermissionDeniedError(absl::StrCat(
        flag, ": cannot write '", path, "': directory '", dir.string(), "' is not writable"));
  }
  return absl::OkStatus();
}

ProgressBar::ProgressBar(std::string label, int64_t total)
    : label_(std::move(label)),
      total_(total),
      enabled_(isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void ProgressBar::Update(int64_t done, const std::string& extra) {
  last_done_ = done;
  last_extra_ = extra;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(100) && done < total_) return;
  last_draw_ = now;
  Draw(done, extra);
}

void ProgressBar::Finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  Draw(last_done_, last_extra_);
  std::fputc('\n', stderr);
}

void ProgressBar::Draw(int64_t done, const std::string& extra) {
  constexpr int kWidth = 30;
  const double fraction = total_ > 0 ? static_cast<double>(done) / total_ : 1.0;
  const int filled = static_cast<int>(fraction * kWidth);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : -1.0;
  std::string bar(static_cast<size_t>(filled), '#');
  bar.append(static_cast<size_t>(kWidth - filled), '.');
  std::fprintf(stderr, "\r%s [%s] %3.0f%% %lld/%lld %.0f/s elapsed %s ETA %s %s\x1b[K",
               label_.c_str(), bar.c_str(), 100.0 * fraction, static_cast<long long>(done),
               static_cast<long long>(total_), rate, FormatDuration(elapsed).c_str(),
               FormatDuration(eta).c_str(), extra.c_str());
  std::fflush(stderr);
}

}  // namespace rtdiff::cli
