#include "client/bench/service_benchmark.h"

#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/bench/bench_cluster.h"
#include "client/lib/synthesis_client.h"
#include "common/base/status_macros.h"
#include "common/checkpoint/checkpoint.h"
#include "common/runtime/child_process.h"
#include "common/runtime/compute_threads.h"
#include "common/synthesis/synthesizer.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string OwnDirectory() {
  std::error_code error;
  const fs::path self = fs::read_symlink("/proc/self/exe", error);
  return error ? std::string(".") : self.parent_path().string();
}

double ProcessCpuSeconds() {
  rusage usage{};
  ::getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) { return t.tv_sec + t.tv_usec * 1e-6; };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

bool SameBatch(const TransitionBatch& a, const TransitionBatch& b) {
  if (a.observations.data != b.observations.data || a.actions.data != b.actions.data ||
      a.rewards != b.rewards || a.next_observations.data != b.next_observations.data ||
      a.terminals != b.terminals || a.timeouts != b.timeouts ||
      a.trajectories.size() != b.trajectories.size()) {
    return false;
  }
  for (size_t i = 0; i < a.trajectories.size(); ++i) {
    const TrajectoryRecord &x = a.trajectories[i], &y = b.trajectories[i];
    if (std::tie(x.job, x.job_seed, x.state_index, x.noise_index, x.length, x.first_transition) !=
        std::tie(y.job, y.job_seed, y.state_index, y.noise_index, y.length, y.first_transition)) {
      return false;
    }
  }
  return true;
}

// Removes the scratch directory however the benchmark ends.
struct ScratchDir {
  std::string path;
  ~ScratchDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

struct PythonStreamRun {
  double seconds = 0;
  double cpu_seconds = 0;
};

// client/bench/python_stream.py reading the streaming request from `target`; its JSON line.
absl::StatusOr<PythonStreamRun> RunPythonStream(const ServiceBenchOptions& o,
                                                const std::string& target, const std::string& dir,
                                                int round) {
  ChildProcess py("/usr/bin/env",
                  {"PYTHONPATH=" + o.python_dir, "/usr/bin/python3", o.python_script, target,
                   "stream", absl::StrCat(o.stream_transitions), absl::StrCat(o.seed)},
                  absl::StrCat(dir, "/python-", round, ".log"));
  const std::string line = py.ReadLineStartingWith("{", std::chrono::hours(1));
  const int code = py.Wait(std::chrono::seconds(30));
  if (line.empty() || code != 0) {
    return absl::InternalError(absl::StrCat("the Python client (", o.python_script,
                                            ") failed with exit code ", code, ": ", py.Stderr()));
  }
  const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || !j.contains("seconds") || j["transitions"] != o.stream_transitions) {
    return absl::InternalError(absl::StrCat("the Python client printed ", line));
  }
  return PythonStreamRun{j["seconds"].get<double>(), j["cpu_seconds"].get<double>()};
}

}  // namespace

absl::StatusOr<ServiceBenchResult> RunServiceBenchmark(const ServiceBenchOptions& options) {
  ServiceBenchResult result;
  ServiceBenchOptions& o = result.options;
  o = options;
  if (o.workers < 1) return absl::InvalidArgumentError("workers must be >= 1");
  if (o.threads < 0) return absl::InvalidArgumentError("threads must be >= 0 (0 = automatic)");
  if (o.num_transitions < 1) return absl::InvalidArgumentError("num_transitions must be >= 1");
  if (o.sampling_steps < 1) return absl::InvalidArgumentError("sampling_steps must be >= 1");
  if (o.repeats < 1) return absl::InvalidArgumentError("repeats must be >= 1");
  if (o.stream_transitions < 1) {
    return absl::InvalidArgumentError("stream_transitions must be >= 1");
  }
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  if (o.threads == 0) o.threads = std::max(1, cores / o.workers);
  if (o.bin_dir.empty()) o.bin_dir = OwnDirectory();

  // Before anything touches LibTorch (building the checkpoints below does).
  RTDIFF_RETURN_IF_ERROR(ConfigureComputeThreads(o.threads * o.workers));
  ScratchDir scratch{
      (fs::temp_directory_path() / absl::StrCat("rtdiff-bench-service-", ::getpid())).string()};
  fs::remove_all(scratch.path);
  fs::create_directories(scratch.path + "/repo");
  const std::string e2e_dir = scratch.path + "/repo/e2e/1";
  if (o.model.empty()) {
    RTDIFF_RETURN_IF_ERROR(WriteUntrainedCheckpoint(e2e_dir, 1024, 6, 0, o.seed));
    result.model = "untrained W1024 depth 6 (Maze2D dims, horizon 32)";
  } else {
    std::error_code error;
    fs::create_directories(fs::path(e2e_dir).parent_path());
    fs::copy(o.model, e2e_dir, fs::copy_options::recursive, error);
    if (error) {
      return absl::InvalidArgumentError(
          absl::StrCat("model ", o.model, ": cannot copy: ", error.message()));
    }
    result.model = o.model;
  }
  RTDIFF_RETURN_IF_ERROR(
      WriteUntrainedCheckpoint(scratch.path + "/repo/stream/1", 16, 0, 16, o.seed));

  // 1. In-process, with as many compute threads as the workers have together (set above).
  RTDIFF_ASSIGN_OR_RETURN(Checkpoint checkpoint, LoadCheckpoint(e2e_dir));
  SynthesisOptions synthesis;
  synthesis.sampling_steps = o.sampling_steps;
  synthesis.ood_truncation = HasOodDetector(checkpoint) && !o.model.empty();
  result.ood_truncation = synthesis.ood_truncation;
  const int64_t obs_dim = checkpoint.model->spec().layout.obs_dim;
  const int64_t action_dim = checkpoint.model->spec().layout.action_dim;
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<Synthesizer> synthesizer,
                          MakeSynthesizer(std::move(checkpoint), synthesis));

  // 2. The same request through the service: a cold request first (one transition: the workers
  // fetch, verify and load the checkpoint), then timed ones on warm workers, as a running service
  // sees them. The in-process and service runs alternate, `repeats` times; the best of each is
  // kept (this machine is shared: the fastest run is the least disturbed one).
  RTDIFF_ASSIGN_OR_RETURN(
      std::unique_ptr<BenchCluster> cluster,
      BenchCluster::Start(o.bin_dir, scratch.path + "/repo", scratch.path, o.workers, o.threads));
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<SynthesisClient> client,
                          SynthesisClient::Create(cluster->target()));
  RemoteSynthesisRequest request;
  request.model = "e2e";
  request.num_transitions = o.num_transitions;
  request.seed = o.seed;
  request.options = synthesis;
  RemoteSynthesisRequest warm_up = request;
  warm_up.num_transitions = 1;
  double first_batch = -1;
  auto start = Clock::now();
  RTDIFF_RETURN_IF_ERROR(client
                             ->Synthesize(
                                 warm_up,
                                 [&](const TransitionBatch&, int64_t) {
                                   if (first_batch < 0) first_batch = SecondsSince(start);
                                   return absl::OkStatus();
                                 },
                                 milliseconds(3600 * 1000))
                             .status());
  result.cold_first_batch_ms = first_batch * 1e3;

  RemoteSynthesisSummary summary;
  for (int repeat = 0; repeat < o.repeats; ++repeat) {
    start = Clock::now();
    RTDIFF_ASSIGN_OR_RETURN(TransitionBatch local,
                            synthesizer->Synthesize(o.num_transitions, o.seed, nullptr, nullptr));
    const double inprocess = SecondsSince(start);

    TransitionBatch remote = TransitionBatch::Empty(obs_dim, action_dim);
    first_batch = -1;
    start = Clock::now();
    RTDIFF_ASSIGN_OR_RETURN(summary, client->Synthesize(
                                         request,
                                         [&](const TransitionBatch& run, int64_t) {
                                           if (first_batch < 0) first_batch = SecondsSince(start);
                                           remote.Append(run, run.size());
                                           return absl::OkStatus();
                                         },
                                         milliseconds(3600 * 1000)));
    const double e2e = SecondsSince(start);
    if (repeat == 0 || inprocess < result.inprocess_seconds) result.inprocess_seconds = inprocess;
    if (repeat == 0 || e2e < result.e2e_seconds) {
      result.e2e_seconds = e2e;
      result.first_batch_ms = first_batch * 1e3;
    }
    if (o.workers == 1) {
      result.identical = result.identical.value_or(true) && SameBatch(local, remote);
    }
  }
  if (summary.transitions != o.num_transitions) {
    return absl::InternalError(absl::StrCat("the service returned ", summary.transitions,
                                            " transitions, expected ", o.num_transitions));
  }
  result.e2e_over_inprocess = result.inprocess_seconds / result.e2e_seconds;
  result.inprocess_transitions_per_s = o.num_transitions / result.inprocess_seconds;
  result.e2e_transitions_per_s = o.num_transitions / result.e2e_seconds;

  // 3. Streaming: a trivially fast job, many transitions. First the job alone, in this process
  // (what the workers' share of the stream costs without any transport).
  RTDIFF_ASSIGN_OR_RETURN(Checkpoint stream_checkpoint,
                          LoadCheckpoint(scratch.path + "/repo/stream/1"));
  SynthesisOptions stream_options;
  stream_options.sampling_steps = 1;
  stream_options.ood_truncation = false;
  stream_options.states_per_job = 512;
  stream_options.noise_control = false;
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<Synthesizer> stream_synthesizer,
                          MakeSynthesizer(std::move(stream_checkpoint), stream_options));
  int64_t job_transitions = 0;
  start = Clock::now();
  for (int64_t job = 0; job_transitions < std::min<int64_t>(o.stream_transitions, 2000000); ++job) {
    RTDIFF_ASSIGN_OR_RETURN(TransitionBatch batch,
                            stream_synthesizer->RunJob(o.seed, job, nullptr));
    job_transitions += batch.size();
  }
  result.stream_job_transitions_per_s = job_transitions / SecondsSince(start);

  // The streaming run gets its own cluster with one compute thread per worker: its jobs have no
  // real matrix products, and idle OpenBLAS threads spinning between them would be measured as
  // transport cost.
  cluster.reset();
  const std::string stream_dir = scratch.path + "/stream-cluster";
  fs::create_directories(stream_dir);
  RTDIFF_ASSIGN_OR_RETURN(cluster, BenchCluster::Start(o.bin_dir, scratch.path + "/repo",
                                                       stream_dir, o.workers, /*threads=*/1));
  RTDIFF_ASSIGN_OR_RETURN(client, SynthesisClient::Create(cluster->target()));
  RemoteSynthesisRequest stream;
  stream.model = "stream";
  stream.num_transitions = o.stream_transitions;
  stream.seed = o.seed;
  stream.options = stream_options;
  int64_t received = 0;
  // One C++ read of the stream into `received` (and result.stream_messages); its status.
  auto read_stream = [&] {
    received = 0;
    result.stream_messages = 0;
    return client
        ->Synthesize(
            stream,
            [&](const TransitionBatch& run, int64_t) {
              received += run.size();
              ++result.stream_messages;
              return absl::OkStatus();
            },
            milliseconds(3600 * 1000))
        .status();
  };
  const double coordinator_cpu = cluster->CoordinatorCpuSeconds();
  const double workers_cpu = cluster->WorkersCpuSeconds();
  const double client_cpu = ProcessCpuSeconds();
  start = Clock::now();
  RTDIFF_RETURN_IF_ERROR(read_stream());
  result.stream_seconds = SecondsSince(start);
  result.stream_cpu_seconds_coordinator = cluster->CoordinatorCpuSeconds() - coordinator_cpu;
  result.stream_cpu_seconds_workers = cluster->WorkersCpuSeconds() - workers_cpu;
  result.stream_cpu_seconds_client = ProcessCpuSeconds() - client_cpu;
  if (received != o.stream_transitions) {
    return absl::InternalError(absl::StrCat("the stream delivered ", received,
                                            " transitions, expected ", o.stream_transitions));
  }
  result.stream_transitions_per_s = received / result.stream_seconds;
  if (o.python_dir.empty() || o.python_script.empty()) return result;

  // 4. The same stream through the Python client, alternated with the C++ client.
  double cpp_best = result.stream_seconds;
  double python_best = 0;
  for (int round = 0; round < 2; ++round) {
    RTDIFF_ASSIGN_OR_RETURN(const PythonStreamRun py,
                            RunPythonStream(o, cluster->target(), stream_dir, round));
    if (python_best == 0 || py.seconds < python_best) {
      python_best = py.seconds;
      result.python_stream_cpu_seconds_client = py.cpu_seconds;
    }
    if (round == 1) break;
    start = Clock::now();
    RTDIFF_RETURN_IF_ERROR(read_stream());
    cpp_best = std::min(cpp_best, SecondsSince(start));
  }
  result.cpp_best_stream_transitions_per_s = o.stream_transitions / cpp_best;
  result.python_stream_transitions_per_s = o.stream_transitions / python_best;
  result.python_over_cpp =
      result.python_stream_transitions_per_s / result.cpp_best_stream_transitions_per_s;
  return result;
}

absl::StatusOr<std::vector<ServiceScalePoint>> RunServiceScaleBenchmark(
    const ServiceScaleOptions& options) {
  ServiceScaleOptions o = options;
  if (o.workers.empty()) return absl::InvalidArgumentError("workers must not be empty");
  for (int k : o.workers) {
    if (k < 1 || k > 256) {
      return absl::InvalidArgumentError(absl::StrCat("workers must be in [1, 256], got ", k));
    }
  }
  if (o.jobs < 1) return absl::InvalidArgumentError("jobs must be >= 1");
  if (o.states_per_job < 1) return absl::InvalidArgumentError("states_per_job must be >= 1");
  if (o.sampling_steps < 1) return absl::InvalidArgumentError("sampling_steps must be >= 1");
  if (o.bin_dir.empty()) o.bin_dir = OwnDirectory();
  RTDIFF_RETURN_IF_ERROR(ConfigureComputeThreads(1));
  ScratchDir scratch{
      (fs::temp_directory_path() / absl::StrCat("rtdiff-bench-scale-", ::getpid())).string()};
  fs::remove_all(scratch.path);
  fs::create_directories(scratch.path + "/repo");
  RTDIFF_RETURN_IF_ERROR(
      o.default_model
          ? WriteUntrainedCheckpoint(scratch.path + "/repo/stream/1", 1024, 6, 0, o.seed)
          : WriteUntrainedCheckpoint(scratch.path + "/repo/stream/1", 16, 0, 16, o.seed));
  SynthesisOptions job;
  job.sampling_steps = o.sampling_steps;
  job.ood_truncation = false;
  job.noise_control = o.default_model;
  job.states_per_job = o.states_per_job;
  const int64_t per_job = o.states_per_job * job.noises_per_state * 32;
  const double row_mib = static_cast<double>(sizeof(float) * (2 * 4 + 2 + 1) + 2) / (1 << 20);

  std::vector<ServiceScalePoint> points;
  for (int k : o.workers) {
    const std::string dir = absl::StrCat(scratch.path, "/k", k);
    fs::create_directories(dir);
    RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<BenchCluster> cluster,
                            BenchCluster::Start(o.bin_dir, scratch.path + "/repo", dir, k, 1));
    RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<SynthesisClient> client,
                            SynthesisClient::Create(cluster->target()));
    // Warm: every worker fetches and loads the checkpoint (2 jobs per worker).
    RemoteSynthesisRequest request;
    request.model = "stream";
    request.seed = o.seed;
    request.options = job;
    request.num_transitions = per_job * 2 * k;
    RTDIFF_RETURN_IF_ERROR(client->SynthesizeAll(request, milliseconds(600 * 1000)).status());

    request.num_transitions = per_job * o.jobs;
    ServiceScalePoint p;
    p.workers = k;
    const double coordinator_cpu = cluster->CoordinatorCpuSeconds();
    const double workers_cpu = cluster->WorkersCpuSeconds();
    const double client_cpu = ProcessCpuSeconds();
    const std::vector<double> sampling_before = cluster->WorkersSamplingSeconds();
    RemoteSynthesisSummary summary;
    const Clock::time_point start = Clock::now();
    RTDIFF_ASSIGN_OR_RETURN(TransitionBatch batch,
                            client->SynthesizeAll(request, milliseconds(3600 * 1000), &summary));
    p.seconds = SecondsSince(start);
    const std::vector<double> sampling_after = cluster->WorkersSamplingSeconds();
    p.min_worker_busy = 1;
    for (size_t w = 0; w < sampling_after.size(); ++w) {
      const double busy = (sampling_after[w] - sampling_before[w]) / p.seconds;
      p.min_worker_busy = std::min(p.min_worker_busy, busy);
      p.mean_worker_busy += busy / static_cast<double>(sampling_after.size());
    }
    p.coordinator_cpu_seconds = cluster->CoordinatorCpuSeconds() - coordinator_cpu;
    p.workers_cpu_seconds = cluster->WorkersCpuSeconds() - workers_cpu;
    p.client_cpu_seconds = ProcessCpuSeconds() - client_cpu;
    p.coordinator_rss_mb = static_cast<double>(cluster->CoordinatorResidentBytes()) / (1 << 20);
    p.jobs = summary.jobs;
    p.transitions = batch.size();
    p.jobs_per_s = static_cast<double>(p.jobs) / p.seconds;
    p.transitions_per_s = static_cast<double>(p.transitions) / p.seconds;
    p.coordinator_cpu_ms_per_job = 1000 * p.coordinator_cpu_seconds / static_cast<double>(p.jobs);
    p.coordinator_cpu_ms_per_mb =
        1000 * p.coordinator_cpu_seconds / (static_cast<double>(p.transitions) * row_mib);
    points.push_back(p);
  }
  return points;
}

absl::StatusOr<std::vector<ServiceLoadPoint>> RunServiceLoadBenchmark(
    const ServiceLoadOptions& options) {
  ServiceLoadOptions o = options;
  if (o.trainers < 1) return absl::InvalidArgumentError("trainers must be >= 1");
  if (o.slow_readers < 0 || o.slow_readers > o.trainers) {
    return absl::InvalidArgumentError("slow_readers must be in [0, trainers]");
  }
  if (!(o.slow_reader_rate > 0)) return absl::InvalidArgumentError("slow_reader_rate must be > 0");
  if (o.workers < 1) return absl::InvalidArgumentError("workers must be >= 1");
  if (o.transitions.empty()) return absl::InvalidArgumentError("transitions must not be empty");
  for (int64_t n : o.transitions) {
    if (n < 1) return absl::InvalidArgumentError("every transitions value must be >= 1");
  }
  if (o.states_per_job < 1) return absl::InvalidArgumentError("states_per_job must be >= 1");
  if (o.bin_dir.empty()) o.bin_dir = OwnDirectory();
  ScratchDir scratch{
      (fs::temp_directory_path() / absl::StrCat("rtdiff-bench-load-", ::getpid())).string()};
  fs::remove_all(scratch.path);
  fs::create_directories(scratch.path + "/repo");
  RTDIFF_RETURN_IF_ERROR(
      WriteUntrainedCheckpoint(scratch.path + "/repo/stream/1", 16, 0, 16, o.seed));
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<BenchCluster> cluster,
                          BenchCluster::Start(o.bin_dir, scratch.path + "/repo", scratch.path,
                                              o.workers, 1, o.coordinator_flags));
  SynthesisOptions job;
  job.sampling_steps = 1;
  job.ood_truncation = false;
  job.noise_control = false;
  job.states_per_job = o.states_per_job;
  std::vector<std::unique_ptr<SynthesisClient>> clients;
  for (int t = 0; t < o.trainers; ++t) {
    RTDIFF_ASSIGN_OR_RETURN(clients.emplace_back(), SynthesisClient::Create(cluster->target()));
  }
  {  // Warm: the workers fetch and load the checkpoint.
    RemoteSynthesisRequest warm;
    warm.model = "stream";
    warm.num_transitions = 1;
    warm.options = job;
    RTDIFF_RETURN_IF_ERROR(clients[0]->SynthesizeAll(warm, milliseconds(600 * 1000)).status());
  }

  std::vector<ServiceLoadPoint> points;
  for (const int64_t n : o.transitions) {
    ServiceLoadPoint p;
    p.transitions = n;
    p.coordinator_rss_mb_before =
        static_cast<double>(cluster->CoordinatorResidentBytes()) / (1 << 20);
    std::atomic<bool> done{false};
    std::atomic<int64_t> peak{cluster->CoordinatorResidentBytes()};
    std::thread sampler([&] {
      while (!done.load()) {
        const int64_t rss = cluster->CoordinatorResidentBytes();
        if (rss > peak.load()) peak.store(rss);
        std::this_thread::sleep_for(milliseconds(20));
      }
    });
    std::vector<absl::Status> results(o.trainers);
    std::vector<double> seconds_of(o.trainers, 0);
    std::vector<std::thread> trainers;
    const Clock::time_point start = Clock::now();
    for (int t = 0; t < o.trainers; ++t) {
      trainers.emplace_back([&, t] {
        const bool slow = t < o.slow_readers;
        RemoteSynthesisRequest request;
        request.model = "stream";
        request.num_transitions = n;
        request.seed = o.seed + 1000 + static_cast<uint64_t>(t);
        request.options = job;
        int64_t received = 0;
        const absl::StatusOr<RemoteSynthesisSummary> summary = clients[t]->Synthesize(
            request,
            [&](const TransitionBatch& run, int64_t) {
              received += run.size();
              if (slow) {  // read no faster than slow_reader_rate
                const auto due =
                    start +
                    std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                        static_cast<double>(received) / o.slow_reader_rate));
                std::this_thread::sleep_until(due);
              }
              return absl::OkStatus();
            },
            milliseconds(3600 * 1000));
        seconds_of[t] = SecondsSince(start);
        results[t] = summary.ok() && received != n
                         ? absl::InternalError(absl::StrCat("stream ", t, " delivered ", received,
                                                            " transitions, expected ", n))
                         : summary.status();
      });
    }
    for (std::thread& t : trainers) t.join();
    p.seconds = SecondsSince(start);
    done.store(true);
    sampler.join();
    p.coordinator_rss_mb_peak = static_cast<double>(peak.load()) / (1 << 20);
    for (int t = 0; t < o.trainers; ++t) {
      if (!results[t].ok()) {
        return absl::Status(results[t].code(),
                            absl::StrCat("trainer ", t, " (N = ", n, "): ", results[t].message()));
      }
      ++p.exact_streams;
      double& slowest =
          t < o.slow_readers ? p.slowest_slow_reader_seconds : p.slowest_fast_reader_seconds;
      slowest = std::max(slowest, seconds_of[t]);
    }
    p.transitions_per_s = static_cast<double>(n) * o.trainers / p.seconds;
    points.push_back(p);
  }
  return points;
}

}  // namespace rtdiff
