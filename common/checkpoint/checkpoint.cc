#include "common/checkpoint/checkpoint.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <filesystem>
#include <map>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/durable_file.h"
#include "common/base/sha256.h"
#include "common/base/status_macros.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

std::string PathIn(const fs::path& dir, const std::string& name) { return (dir / name).string(); }

// ---------------------------------------------------------------------------------------------
// Saving.

fs::path WithoutTrailingSeparator(const std::string& dir) {
  fs::path p = fs::path(dir).lexically_normal();
  if (p.filename().empty() && p.has_parent_path()) p = p.parent_path();
  return p;
}

std::string UniqueSuffix() {
  static std::atomic<uint64_t> counter{0};
  const auto now = std::chrono::steady_clock::now().time_since_epoch().count();
  return absl::StrCat(::getpid(), "-", now, "-", counter.fetch_add(1));
}

absl::Status CheckReplaceable(const fs::path& target) {
  std::error_code ec;
  if (!fs::is_directory(target, ec)) {
    return absl::FailedPreconditionError(absl::StrCat(
        target.string(),
        ": exists and is not a directory; option `overwrite` replaces checkpoints only"));
  }
  const bool empty = fs::is_empty(target, ec);
  if (!empty && !fs::exists(target / kManifestFile, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat(target.string(), ": exists and holds no ", kManifestFile,
                     "; refusing to replace a directory that is not a checkpoint, even with option "
                     "`overwrite`"));
  }
  return absl::OkStatus();
}

absl::Status CheckPool(const DiffusionModel& model, const StatePool& pool) {
  const int64_t obs_dim = model.spec().layout.obs_dim;
  const FloatMatrix& s = pool.states;
  if (s.rows > 0 && s.cols != obs_dim) {
    return absl::InvalidArgumentError(absl::StrCat(
        "state pool has ", s.cols, " columns, expected the model's obs_dim ", obs_dim));
  }
  if (s.rows < 0 || static_cast<int64_t>(s.data.size()) != s.rows * s.cols) {
    return absl::InvalidArgumentError(absl::StrCat("state pool holds ", s.data.size(),
                                                   " floats for ", s.rows, " rows of ", s.cols));
  }
  if (static_cast<int64_t>(pool.terminal.size()) != s.rows) {
    return absl::InvalidArgumentError(absl::StrCat("state pool has ", pool.terminal.size(),
                                                   " terminal flags for ", s.rows, " states"));
  }
  return absl::OkStatus();
}

// Writes every file into `temp` (an existing, empty directory).
absl::Status WriteContents(const fs::path& temp, const DiffusionModel& model,
                           const TrainSummary& summary, const StatePool& pool,
                           const std::vector<CheckpointExtraFile>& extra_files,
                           const FileOps& ops) {
  const std::string weights_path = PathIn(temp, kWeightsFile);
  RTDIFF_RETURN_IF_ERROR(model.SaveWeights(weights_path));
  RTDIFF_RETURN_IF_ERROR(ops.Sync(weights_path, /*directory=*/false));
  RTDIFF_RETURN_IF_ERROR(ops.WriteFile(PathIn(temp, kStatePoolFile), EncodeStatePool(pool)));
  RTDIFF_RETURN_IF_ERROR(
      ops.WriteFile(PathIn(temp, kLossLogFile), EncodeLossLog(summary.loss_log)));

  std::vector<std::string> names = {kWeightsFile, kStatePoolFile, kLossLogFile};
  for (const CheckpointExtraFile& extra : extra_files) {
    RTDIFF_RETURN_IF_ERROR(ops.WriteFile(PathIn(temp, extra.name), extra.contents));
    names.push_back(extra.name);
  }
  std::map<std::string, CheckpointFileEntry> files;
  for (const std::string& name : names) {
    const std::string path = PathIn(temp, name);
    CheckpointFileEntry& entry = files[name];
    RTDIFF_ASSIGN_OR_RETURN(entry.sha256, Sha256OfFile(path));
    std::error_code ec;
    entry.bytes = static_cast<int64_t>(fs::file_size(path, ec));
    if (ec) return IoError(path, "cannot read its size", ec.value());
  }
  RTDIFF_RETURN_IF_ERROR(ops.WriteFile(
      PathIn(temp, kManifestFile),
      ManifestText(model.spec(), model.normalizer().stats(), summary, pool.states.rows, files)));
  return ops.Sync(temp.string(), /*directory=*/true);
}

// Renames `temp` to `target`, moving an existing `target` aside first and deleting it after.
absl::Status Install(const fs::path& temp, const fs::path& target, bool replace,
                     const FileOps& ops) {
  std::error_code ec;
  fs::path old;
  if (replace) {
    old = target.parent_path() /
          absl::StrCat(".", target.filename().string(), ".old-", UniqueSuffix());
    ec = ops.Rename(target, old);
    if (ec) return IoError(target.string(), "cannot move the old checkpoint aside", ec.value());
  }
  ec = ops.Rename(temp, target);
  if (ec) {
    const int err = ec.value();
    if (replace) {
      // Put the old checkpoint back. If even that fails, say where it is: nothing is deleted.
      ec = ops.Rename(old, target);
      if (ec) {
        return IoError(
            target.string(),
            absl::StrCat("cannot rename the new checkpoint into place (",
                         std::generic_category().message(err),
                         ") nor the old one back; the old checkpoint is at ", old.string()),
            ec.value());
      }
    }
    if (err == EEXIST || err == ENOTEMPTY) {
      return absl::AlreadyExistsError(absl::StrCat(
          target.string(), ": appeared while saving; set option `overwrite` to replace it"));
    }
    return IoError(target.string(), "cannot rename the new checkpoint into place", err);
  }
  // The new checkpoint is in place: from here on, failures are not the caller's to handle.
  if (replace) fs::remove_all(old, ec);
  const fs::path parent = target.parent_path();
  ops.Sync(parent.empty() ? "." : parent.string(), /*directory=*/true).IgnoreError();
  return absl::OkStatus();
}

}  // namespace

absl::Status SaveCheckpoint(const std::string& dir, const DiffusionModel& model,
                            const TrainSummary& summary, const StatePool& pool, bool overwrite,
                            const std::vector<CheckpointExtraFile>& extra_files,
                            const FileOps& file_ops) {
  std::vector<std::string> seen = {kManifestFile, kWeightsFile, kStatePoolFile, kLossLogFile};
  for (const CheckpointExtraFile& extra : extra_files) {
    const bool plain = !extra.name.empty() && extra.name.find('/') == std::string::npos &&
                       extra.name != "." && extra.name != ".." && extra.name[0] != '.';
    if (!plain || std::find(seen.begin(), seen.end(), extra.name) != seen.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(dir, ": extra checkpoint file '", extra.name,
                       "' must be a plain, unique file name other than the standard files"));
    }
    seen.push_back(extra.name);
  }
  const fs::path target = WithoutTrailingSeparator(dir);
  if (target.empty() || target.filename() == "." || target.filename() == "..") {
    return absl::InvalidArgumentError(
        absl::StrCat("'", dir, "' cannot name a new checkpoint directory"));
  }
  RTDIFF_RETURN_IF_ERROR(CheckPool(model, pool));
  std::error_code ec;
  const bool exists = fs::exists(fs::symlink_status(target, ec));
  if (exists && !overwrite) {
    return absl::AlreadyExistsError(
        absl::StrCat(dir, ": already exists; set option `overwrite` to replace it"));
  }
  if (exists) RTDIFF_RETURN_IF_ERROR(CheckReplaceable(target));

  // Create missing parents, remembering them (deepest last) to remove them again on failure.
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::vector<fs::path> created;
  for (fs::path p = parent; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    created.insert(created.begin(), p);
    if (!p.has_parent_path() || p.parent_path() == p) break;
  }
  for (const fs::path& p : created) {
    if (!fs::create_directory(p, ec) && ec) {
      for (auto it = created.rbegin(); it != created.rend(); ++it) fs::remove(*it, ec);
      return IoError(p.string(), "cannot create the checkpoint's parent directory", ec.value());
    }
  }

  const fs::path temp =
      parent / absl::StrCat(".", target.filename().string(), ".tmp-", UniqueSuffix());
  absl::Status status;
  if (!fs::create_directory(temp, ec)) {
    status =
        IoError(temp.string(), "cannot create a temporary directory", ec ? ec.value() : EEXIST);
  } else {
    status = WriteContents(temp, model, summary, pool, extra_files, file_ops);
    if (status.ok()) status = Install(temp, target, exists, file_ops);
  }
  if (!status.ok()) {
    fs::remove_all(temp, ec);
    for (auto it = created.rbegin(); it != created.rend(); ++it) fs::remove(*it, ec);
  }
  return status;
}

absl::StatusOr<Checkpoint> LoadCheckpoint(const std::string& dir) {
  Checkpoint out;
  RTDIFF_ASSIGN_OR_RETURN(const CheckpointManifest manifest, VerifyCheckpointManifest(dir));
  out.manifest_json = manifest.text;
  out.dir = dir;

  absl::StatusOr<std::unique_ptr<DiffusionModel>> model =
      DiffusionModel::Create(manifest.spec, manifest.stats, /*init_seed=*/0);
  if (!model.ok()) {
    return absl::Status(model.status().code(),
                        absl::StrCat(PathIn(dir, kManifestFile), ": ", model.status().message()));
  }
  out.model = std::move(model).value();
  RTDIFF_RETURN_IF_ERROR(out.model->LoadWeights(PathIn(dir, kWeightsFile)));

  RTDIFF_ASSIGN_OR_RETURN(const std::string pool_bytes,
                          ReadVerifiedFile(dir, kStatePoolFile, manifest));
  RTDIFF_ASSIGN_OR_RETURN(
      out.pool, DecodeStatePool(PathIn(dir, kStatePoolFile), pool_bytes, manifest.pool_rows,
                                manifest.spec.layout.obs_dim));
  RTDIFF_ASSIGN_OR_RETURN(const std::string log_text,
                          ReadVerifiedFile(dir, kLossLogFile, manifest));
  out.summary = manifest.summary;
  RTDIFF_ASSIGN_OR_RETURN(out.summary.loss_log, DecodeLossLog(PathIn(dir, kLossLogFile), log_text));
  for (const auto& [name, entry] : manifest.files) {
    if (name != kWeightsFile && name != kStatePoolFile && name != kLossLogFile) {
      out.extra_files.push_back(name);
    }
  }
  return out;
}

}  // namespace rtdiff
