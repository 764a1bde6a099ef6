#include "client/cli/synthesize_command.h"

#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cli/cli_support.h"
#include "client/cli/minari_output.h"
#include "client/cli/synthesis_flags.h"
#include "client/lib/synthesis_client.h"
#include "common/base/status_macros.h"
#include "common/checkpoint/checkpoint.h"
#include "common/data/dataset_file.h"
#include "common/data/minari_dataset.h"
#include "common/data/npz_file.h"
#include "common/data/synthetic_file.h"
#include "common/rpc/transport_flags.h"
#include "common/runtime/compute_threads.h"
#include "common/synthesis/synthesizer.h"

namespace rtdiff::cli {
namespace {

std::atomic<bool> g_cancel{false};
extern "C" void HandleSynthesisInterrupt(int) { g_cancel.store(true); }

// --out: SynthER's .npz (no trajectory metadata), the HDF5 synthetic file, or a Minari dataset
// directory (one episode per trajectory, its record in the episode's attributes).
absl::Status WriteOutput(const std::string& path, const std::string& format,
                         const std::string& dataset_id, const std::string& env_name,
                         const TransitionBatch& batch) {
  if (format == "npz" || (format.empty() && IsNpzPath(path))) {
    return WriteNpzDataset(path, batch.ToDataset());
  }
  if (format == "minari") {
    Dataset d = batch.ToDataset();
    d.env_name = env_name;
    MinariWriteOptions options = MinariOptionsFor(
        env_name, dataset_id.empty() ? DefaultMinariDatasetId(path) : dataset_id,
        "rtdiff synthesize (RTDiff reverse synthesis)", "synthetic trajectories, one episode each");
    options.trajectories = batch.trajectories;
    return WriteMinariDataset(path, d, options);
  }
  return WriteSyntheticFile(path, env_name, batch);
}

absl::Status CheckOutputFlags(const std::string& format, const std::string& dataset_id,
                              const std::string& out) {
  if (!format.empty() && format != "hdf5" && format != "npz" && format != "minari") {
    return UsageError("--format",
                      absl::StrCat("unknown format '", format, "', expected hdf5, npz or minari"));
  }
  if (!dataset_id.empty() && format != "minari") {
    return UsageError("--dataset-id", "is for --format minari only");
  }
  // A Minari dataset is a directory; the writer checks what is there.
  if (format == "minari") return absl::OkStatus();
  return CheckOutputPathWritable("--out", out);
}

struct SynthesizeFlags {
  std::string model;
  int64_t num_transitions = 0;
  uint64_t seed = 0;
  SynthesisOptions options;  // the flags of the options table (synthesis_flags.h)
  int threads = 0;
  std::string server;
  TransportOptions transport;  // --tls-* / --insecure for --server
  std::string token_file;      // --auth-token-file
  double deadline_s = 3600;
  std::string out;
  std::string format;  // "" = from --out: .npz → npz, else hdf5
  std::string dataset_id;
};

// Remote mode: the same request through a coordinator; the file is the same as local mode's.
absl::Status RunRemote(const SynthesizeFlags& f) {
  if (!(f.deadline_s > 0)) {
    return UsageError("--deadline", absl::StrCat("must be > 0 seconds, got ", f.deadline_s));
  }
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<SynthesisClient> client,
                          SynthesisClient::Create(f.server, f.transport, f.token_file));
  absl::StatusOr<RemoteModelInfo> info = client->GetModel(f.model);
  if (!info.ok()) {
    return absl::Status(info.status().code(),
                        absl::StrCat(f.server, ": ", info.status().message()));
  }
  RemoteSynthesisRequest request;
  request.model = f.model;
  request.num_transitions = f.num_transitions;
  request.seed = f.seed;
  request.options = f.options;
  const auto start = std::chrono::steady_clock::now();
  RemoteSynthesisSummary summary;
  g_cancel.store(false);
  auto previous = std::signal(SIGINT, HandleSynthesisInterrupt);
  absl::StatusOr<TransitionBatch> batch = client->SynthesizeAll(
      request, std::chrono::milliseconds(static_cast<int64_t>(f.deadline_s * 1000)), &summary,
      &g_cancel);
  std::signal(SIGINT, previous);
  if (!batch.ok()) {
    return absl::Status(batch.status().code(),
                        absl::StrCat(f.server, ": ", batch.status().message()));
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RTDIFF_RETURN_IF_ERROR(WriteOutput(f.out, f.format, f.dataset_id, info->env_name, *batch));
  std::printf(
      "wrote %s: %lld transitions from %lld trajectories via %s (%s, %lld jobs, %lld "
      "retried, %lld cut by the OOD detector%s) in %.1f s (%.0f transitions/s)\n",
      f.out.c_str(), static_cast<long long>(batch->size()),
      static_cast<long long>(summary.trajectories), f.server.c_str(), summary.model.c_str(),
      static_cast<long long>(summary.jobs), static_cast<long long>(summary.jobs_retried),
      static_cast<long long>(summary.truncated),
      summary.resumes > 0 ? absl::StrCat(", resumed ", summary.resumes, "x").c_str() : "", seconds,
      batch->size() / seconds);
  return absl::OkStatus();
}

absl::Status RunSynthesize(const SynthesizeFlags& f) {
  if (f.num_transitions <= 0) {
    return UsageError("--num-transitions", absl::StrCat("must be > 0, got ", f.num_transitions));
  }
  RTDIFF_RETURN_IF_ERROR(CheckSynthesisOptionFlags(f.options));
  RTDIFF_RETURN_IF_ERROR(CheckOutputFlags(f.format, f.dataset_id, f.out));
  if (!f.server.empty()) return RunRemote(f);
  absl::Status threads = ConfigureComputeThreads(f.threads);
  if (!threads.ok()) return UsageError("--threads", std::string(threads.message()));

  RTDIFF_ASSIGN_OR_RETURN(Checkpoint checkpoint, LoadCheckpoint(f.model));
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<Synthesizer> synthesizer,
                          MakeSynthesizer(std::move(checkpoint), f.options));
  ProgressBar bar("synthesize", f.num_transitions);
  g_cancel.store(false);
  auto previous = std::signal(SIGINT, HandleSynthesisInterrupt);
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<TransitionBatch> batch = synthesizer->Synthesize(
      f.num_transitions, f.seed, [&bar](int64_t done, int64_t) { bar.Update(done); }, &g_cancel);
  std::signal(SIGINT, previous);
  bar.Finish();
  if (!batch.ok()) return batch.status();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RTDIFF_RETURN_IF_ERROR(
      WriteOutput(f.out, f.format, f.dataset_id, synthesizer->env_name(), *batch));
  int64_t cut = 0;
  double mean_length = 0;
  for (const TrajectoryRecord& t : batch->trajectories) {
    cut += t.cut_distance >= 0;
    mean_length += static_cast<double>(t.length) / batch->trajectories.size();
  }
  std::printf(
      "wrote %s: %lld transitions from %zu trajectories (mean length %.2f, %lld cut by "
      "the OOD detector) in %.1f s (%.0f transitions/s)\n",
      f.out.c_str(), static_cast<long long>(batch->size()), batch->trajectories.size(), mean_length,
      static_cast<long long>(cut), seconds, batch->size() / seconds);
  return absl::OkStatus();
}

}  // namespace

void RegisterSynthesizeCommand(CLI::App& app, int* exit_code) {
  auto f = std::make_shared<SynthesizeFlags>();
  CLI::App* cmd = app.add_subcommand("synthesize", "Generate synthetic transitions from a model");
  cmd->add_option("--model", f->model,
                  "Checkpoint directory, or with --server a model name (name or name@version)")
      ->required();
  cmd->add_option("--server", f->server, "Coordinator HOST:PORT: synthesize through the service");
  AddTransportFlags(*cmd, f->transport, "the coordinator's", &f->token_file);
  cmd->add_option("--deadline", f->deadline_s, "Remote request deadline in seconds")
      ->default_val(3600);
  cmd->add_option("--num-transitions", f->num_transitions, "Exactly this many transitions")
      ->required();
  cmd->add_option("--seed", f->seed, "Request seed")->default_val(0);
  AddSynthesisOptionFlags(*cmd, &f->options);
  cmd->add_option("--threads", f->threads,
                  "Compute threads (default: cores; remote mode uses the workers' setting)")
      ->default_val(0);
  cmd->add_option("--out", f->out,
                  "Output: .npz for SynthER's layout (five float32 arrays and timeouts), a "
                  "directory with --format minari, anything else HDF5 (D4RL's layout with "
                  "trajectories/ metadata)")
      ->required();
  cmd->add_option("--format", f->format,
                  "hdf5 | npz | minari (default: npz for a .npz name, else hdf5)");
  cmd->add_option("--dataset-id", f->dataset_id,
                  "--format minari: the dataset id (default: the directory's name with -v0)");
  cmd->callback([f, exit_code] { *exit_code = ReportAndExitCode(RunSynthesize(*f)); });
}

}  // namespace rtdiff::cli
