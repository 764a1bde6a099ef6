#include "client/cli/bench_commands.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/bench/agent_benchmark.h"
#include "client/bench/dataset_read_benchmark.h"
#include "client/bench/sampler_benchmark.h"
#include "client/bench/service_benchmark.h"
#include "client/cli/cli_support.h"
#include "client/cli/python_plot.h"
#include "common/base/status_macros.h"
#include "common/runtime/compute_threads.h"

namespace rtdiff::cli {
namespace {

struct SamplerFlags {
  SamplerBenchOptions options;
  int threads = 0;        // 0 = cores
  int torch_threads = 0;  // 0 = as ConfigureComputeThreads set it
  bool json = false;
};

absl::Status CheckFlags(const SamplerFlags& f) {
  const SamplerBenchOptions& o = f.options;
  for (auto [flag, value] :
       {std::pair{"--width", o.width}, std::pair{"--depth", o.depth}, std::pair{"--batch", o.batch},
        std::pair{"--horizon", o.horizon}, std::pair{"--steps", o.steps},
        std::pair{"--repeats", o.repeats}, std::pair{"--training-steps", o.training_steps}}) {
    if (value < 1) return UsageError(flag, absl::StrCat("must be > 0, got ", value));
  }
  if (f.threads < 0) {
    return UsageError("--threads", absl::StrCat("must be >= 0 (0 = cores), got ", f.threads));
  }
  if (f.torch_threads < 0) {
    return UsageError(
        "--torch-threads",
        absl::StrCat("must be >= 0 (0 = the --threads setting), got ", f.torch_threads));
  }
  return absl::OkStatus();
}

void PrintTable(const SamplerBenchResult& r) {
  const SamplerBenchOptions& o = r.options;
  std::printf(
      "sampler benchmark: W=%lld depth=%lld batch=%lld horizon=%lld (sample dim %lld), "
      "%lld Heun steps = %lld evaluations, best of %lld\n",
      static_cast<long long>(o.width), static_cast<long long>(o.depth),
      static_cast<long long>(o.batch), static_cast<long long>(o.horizon),
      static_cast<long long>(r.sample_dim), static_cast<long long>(o.steps),
      static_cast<long long>(r.evaluations), static_cast<long long>(o.repeats));
  std::printf("threads: %d configured, LibTorch intra-op %d; BLAS: %s\n", r.threads,
              r.torch_intra_op_threads, r.blas.c_str());
  std::printf("  %-56s %10s %9s %7s\n", "measurement", "ms/eval", "GFLOP/s", "vs mm");
  const double evals = static_cast<double>(r.evaluations);
  std::printf("  %-56s %10.3f %9.1f %7.3f\n", "torch::mm at the same shapes (roof: fastest layout)",
              r.mm_seconds / evals * 1e3, r.mm_gflops, 1.0);
  const double flops_per_eval = r.mm_gflops * 1e9 * r.mm_seconds / evals;
  for (const MmLayoutTiming& m : r.mm_layouts) {
    std::printf("  %-56s %10.3f %9.1f %7.3f\n",
                absl::StrCat("torch::mm ", MmLayoutName(m.layout)).c_str(),
                flops_per_eval / (m.gflops * 1e9) * 1e3, m.gflops, m.gflops / r.mm_gflops);
  }
  std::printf("  %-56s %10.3f %9.1f %7.3f\n", "sampler: DiffusionModel::Sample()",
              r.seconds / evals * 1e3, r.gflops, r.roof_ratio);
  if (!r.formulations.empty()) {
    std::printf("  formulations, one pass each (vs the fastest one-pass mm in the same rounds):\n");
  }
  for (const FormulationTiming& f : r.formulations) {
    std::printf("  %-56s %10.3f %9.1f %7.3f\n", f.name.c_str(), f.ms_per_eval, f.gflops,
                f.roof_ratio);
  }
  if (r.training_step_seconds > 0) {
    std::printf("  %-56s %10.3f %9.1f %7.3f\n", "training step (3x forward MACs), ms/step",
                r.training_step_seconds * 1e3, r.training_gflops, r.training_roof_ratio);
  }
  std::printf("roof_ratio %.3f; %.1f trajectories/s at %lld steps, %.2f at 128 steps\n",
              r.roof_ratio, r.trajectories_per_s, static_cast<long long>(o.steps),
              r.trajectories_per_s_at_128_steps);
}

nlohmann::json ToJson(const SamplerBenchResult& r) {
  const SamplerBenchOptions& o = r.options;
  nlohmann::json mm_layouts = nlohmann::json::array();
  for (const MmLayoutTiming& m : r.mm_layouts) {
    mm_layouts.push_back({{"layout", MmLayoutName(m.layout)}, {"gflops", m.gflops}});
  }
  nlohmann::json formulations = nlohmann::json::array();
  for (const FormulationTiming& f : r.formulations) {
    formulations.push_back({{"name", f.name},
                            {"ms_per_eval", f.ms_per_eval},
                            {"gflops", f.gflops},
                            {"roof_ratio", f.roof_ratio}});
  }
  nlohmann::json j = {{"width", o.width},
                      {"depth", o.depth},
                      {"batch", o.batch},
                      {"horizon", o.horizon},
                      {"obs_dim", o.obs_dim},
                      {"action_dim", o.action_dim},
                      {"steps", o.steps},
                      {"repeats", o.repeats},
                      {"timing", "best of repeats"},
                      {"sample_dim", r.sample_dim},
                      {"macs_per_row", r.macs_per_row},
                      {"evaluations", r.evaluations},
                      {"seconds", r.seconds},
                      {"mm_seconds", r.mm_seconds},
                      {"gflops", r.gflops},
                      {"mm_gflops", r.mm_gflops},
                      {"mm_layouts", mm_layouts},
                      {"roof_ratio", r.roof_ratio},
                      {"trajectories_per_s", r.trajectories_per_s},
                      {"trajectories_per_s_at_128_steps", r.trajectories_per_s_at_128_steps},
                      {"threads", r.threads},
                      {"torch_intra_op_threads", r.torch_intra_op_threads},
                      {"blas_threads", r.blas_threads},
                      {"blas", r.blas},
                      {"formulations", formulations}};
  if (r.training_step_seconds > 0) {
    j["training_step_seconds"] = r.training_step_seconds;
    j["training_gflops"] = r.training_gflops;
    j["training_roof_ratio"] = r.training_roof_ratio;
  }
  return j;
}

absl::Status RunSampler(SamplerFlags f) {
  RTDIFF_RETURN_IF_ERROR(CheckFlags(f));
  RTDIFF_RETURN_IF_ERROR(ConfigureComputeThreads(f.threads));
  f.options.intra_op_threads = f.torch_threads;
  RTDIFF_ASSIGN_OR_RETURN(SamplerBenchResult result, RunSamplerBenchmark(f.options));
  PrintTable(result);
  if (f.json) std::printf("%s\n", ToJson(result).dump().c_str());
  return absl::OkStatus();
}

struct ServiceFlags {
  ServiceBenchOptions options;
  bool json = false;
  std::vector<int> scale;  // --scale: run the capacity measurement instead
  int64_t scale_jobs = 400;
  bool scale_default_model = false;
  int64_t scale_steps = 1;
  int64_t scale_states_per_job = 8;
  std::string python_dir;   // --python: also read the stream with the Python client
  ServiceLoadOptions load;  // --load: the load measurement instead
  int64_t load_request_buffer_mb = 0, load_buffer_mb = 0;  // 0 = the coordinator's defaults
};

absl::Status RunServiceScale(const ServiceFlags& f) {
  ServiceScaleOptions o;
  o.workers = f.scale;
  o.jobs = f.scale_jobs;
  o.seed = f.options.seed;
  o.default_model = f.scale_default_model;
  o.sampling_steps = f.scale_steps;
  o.states_per_job = f.scale_states_per_job;
  if (o.sampling_steps < 1) {
    return UsageError("--scale-steps", absl::StrCat("must be > 0, got ", o.sampling_steps));
  }
  if (o.states_per_job < 1) {
    return UsageError("--scale-states-per-job",
                      absl::StrCat("must be > 0, got ", o.states_per_job));
  }
  for (int k : o.workers) {
    if (k < 1 || k > 256)
      return UsageError("--scale", absl::StrCat("must be in [1, 256], got ", k));
  }
  if (o.jobs < 1) return UsageError("--scale-jobs", absl::StrCat("must be > 0, got ", o.jobs));
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<ServiceScalePoint> points, RunServiceScaleBenchmark(o));
  std::printf(
      "service scale: one request of %lld %s jobs (%lld transitions each, %lld Heun steps) per "
      "point, K workers with one slot and one thread each, on %u cores\n",
      static_cast<long long>(o.jobs), o.default_model ? "default-model (W1024 depth 6)" : "tiny",
      static_cast<long long>(o.states_per_job * 8 * 32), static_cast<long long>(o.sampling_steps),
      std::max(1u, std::thread::hardware_concurrency()));
  std::printf("  %4s %9s %12s %13s %15s %14s %9s %12s %9s %9s\n", "K", "jobs/s", "Mtrans/s",
              "coord CPU s", "coord ms/job", "coord ms/MiB", "coord MB", "workers CPU", "busy min",
              "busy avg");
  nlohmann::json all = nlohmann::json::array();
  for (const ServiceScalePoint& p : points) {
    std::printf("  %4d %9.1f %12.3f %13.3f %15.3f %14.3f %9.1f %12.2f %9.3f %9.3f\n", p.workers,
                p.jobs_per_s, p.transitions_per_s / 1e6, p.coordinator_cpu_seconds,
                p.coordinator_cpu_ms_per_job, p.coordinator_cpu_ms_per_mb, p.coordinator_rss_mb,
                p.workers_cpu_seconds, p.min_worker_busy, p.mean_worker_busy);
    all.push_back({{"workers", p.workers},
                   {"jobs", p.jobs},
                   {"transitions", p.transitions},
                   {"seconds", p.seconds},
                   {"jobs_per_s", p.jobs_per_s},
                   {"transitions_per_s", p.transitions_per_s},
                   {"coordinator_cpu_seconds", p.coordinator_cpu_seconds},
                   {"coordinator_cpu_ms_per_job", p.coordinator_cpu_ms_per_job},
                   {"coordinator_cpu_ms_per_mb", p.coordinator_cpu_ms_per_mb},
                   {"coordinator_rss_mb", p.coordinator_rss_mb},
                   {"workers_cpu_seconds", p.workers_cpu_seconds},
                   {"client_cpu_seconds", p.client_cpu_seconds},
                   {"min_worker_busy", p.min_worker_busy},
                   {"mean_worker_busy", p.mean_worker_busy}});
  }
  if (points.size() >= 2) {
    std::printf("  jobs/s at K=%d over K=%d: %.3f\n", points[1].workers, points[0].workers,
                points[1].jobs_per_s / points[0].jobs_per_s);
  }
  if (f.json) std::printf("%s\n", all.dump().c_str());
  return absl::OkStatus();
}

absl::Status RunServiceLoad(const ServiceFlags& f) {
  ServiceLoadOptions o = f.load;
  o.seed = f.options.seed;
  if (o.slow_readers < 0 || o.slow_readers > o.trainers) {
    return UsageError("--load-slow", absl::StrCat("must be in [0, --load], got ", o.slow_readers));
  }
  if (!(o.slow_reader_rate > 0)) {
    return UsageError("--load-slow-rate", absl::StrCat("must be > 0, got ", o.slow_reader_rate));
  }
  if (o.workers < 1) {
    return UsageError("--load-workers", absl::StrCat("must be >= 1, got ", o.workers));
  }
  for (int64_t n : o.transitions) {
    if (n < 1) return UsageError("--load-transitions", absl::StrCat("must be > 0, got ", n));
  }
  for (auto [flag, value] : {std::pair{"--request-buffer-mb", f.load_request_buffer_mb},
                             std::pair{"--buffer-mb", f.load_buffer_mb}}) {
    if (value < 0) {
      return UsageError(absl::StrCat("--load", std::string(flag).substr(1)),
                        absl::StrCat("must be >= 0, got ", value));
    }
    if (value > 0)
      o.coordinator_flags.insert(o.coordinator_flags.end(), {flag, absl::StrCat(value)});
  }
  if (o.trainers > 64)
    o.coordinator_flags.insert(o.coordinator_flags.end(),
                               {"--max-requests", absl::StrCat(o.trainers)});
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<ServiceLoadPoint> points, RunServiceLoadBenchmark(o));
  std::printf(
      "service load: %d concurrent trainers (%d reading at most %.0f transitions/s), %d one-slot "
      "workers, tiny jobs of %lld transitions; coordinator flags: %s\n",
      o.trainers, o.slow_readers, o.slow_reader_rate, o.workers,
      static_cast<long long>(o.states_per_job * 8 * 32),
      o.coordinator_flags.empty() ? "defaults" : absl::StrJoin(o.coordinator_flags, " ").c_str());
  std::printf("  %10s %7s %9s %12s %12s %11s %12s %12s\n", "N", "exact", "seconds", "fast max s",
              "slow max s", "Mtrans/s", "RSS MB pre", "RSS MB peak");
  nlohmann::json all = nlohmann::json::array();
  for (const ServiceLoadPoint& p : points) {
    std::printf("  %10lld %4d/%-2d %9.2f %12.2f %12.2f %11.3f %12.1f %12.1f\n",
                static_cast<long long>(p.transitions), p.exact_streams, o.trainers, p.seconds,
                p.slowest_fast_reader_seconds, p.slowest_slow_reader_seconds,
                p.transitions_per_s / 1e6, p.coordinator_rss_mb_before, p.coordinator_rss_mb_peak);
    all.push_back({{"transitions", p.transitions},
                   {"trainers", o.trainers},
                   {"slow_readers", o.slow_readers},
                   {"exact_streams", p.exact_streams},
                   {"seconds", p.seconds},
                   {"slowest_fast_reader_seconds", p.slowest_fast_reader_seconds},
                   {"slowest_slow_reader_seconds", p.slowest_slow_reader_seconds},
                   {"transitions_per_s", p.transitions_per_s},
                   {"coordinator_rss_mb_before", p.coordinator_rss_mb_before},
                   {"coordinator_rss_mb_peak", p.coordinator_rss_mb_peak}});
  }
  if (points.size() >= 2) {
    std::printf("  peak RSS, largest N minus smallest: %+.1f MB\n",
                points.back().coordinator_rss_mb_peak - points.front().coordinator_rss_mb_peak);
  }
  if (f.json) std::printf("%s\n", all.dump().c_str());
  return absl::OkStatus();
}

absl::Status RunService(const ServiceFlags& f) {
  if (!f.scale.empty()) return RunServiceScale(f);
  if (f.load.trainers > 0) return RunServiceLoad(f);
  const ServiceBenchOptions& o = f.options;
  if (o.workers < 1) return UsageError("--workers", absl::StrCat("must be >= 1, got ", o.workers));
  if (o.threads < 0) {
    return UsageError("--threads",
                      absl::StrCat("must be >= 0 (0 = cores / workers), got ", o.threads));
  }
  if (o.repeats < 1) return UsageError("--repeats", absl::StrCat("must be >= 1, got ", o.repeats));
  for (auto [flag, value] :
       {std::pair{"--num-transitions", o.num_transitions}, std::pair{"--steps", o.sampling_steps},
        std::pair{"--stream-transitions", o.stream_transitions}}) {
    if (value < 1) return UsageError(flag, absl::StrCat("must be > 0, got ", value));
  }
  ServiceBenchOptions with_python = o;
  if (!f.python_dir.empty()) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(f.python_dir + "/rtdiff/__init__.py", ec)) {
      return UsageError("--python", absl::StrCat(f.python_dir,
                                                 " holds no rtdiff package (expected the "
                                                 "build's python/ folder)"));
    }
    with_python.python_dir = f.python_dir;
    RTDIFF_ASSIGN_OR_RETURN(
        with_python.python_script,
        FindSharedScript("python_stream.py", "RTDIFF_PYTHON_STREAM_SCRIPT", "--python"));
  }
  RTDIFF_ASSIGN_OR_RETURN(ServiceBenchResult r, RunServiceBenchmark(with_python));
  const ServiceBenchOptions& ro = r.options;
  std::printf(
      "service benchmark: %s, %lld transitions at %lld Heun steps (OOD truncation %s), "
      "seed %llu; %d worker(s) x %d compute threads, in-process %d threads\n",
      r.model.c_str(), static_cast<long long>(ro.num_transitions),
      static_cast<long long>(ro.sampling_steps), r.ood_truncation ? "on" : "off",
      static_cast<unsigned long long>(ro.seed), ro.workers, ro.threads, ro.workers * ro.threads);
  std::printf("  %-40s %10.3f s %14.0f transitions/s\n", "in-process Synthesizer",
              r.inprocess_seconds, r.inprocess_transitions_per_s);
  std::printf("  %-40s %10.3f s %14.0f transitions/s\n", "coordinator + workers (loopback)",
              r.e2e_seconds, r.e2e_transitions_per_s);
  std::printf(
      "  e2e_over_inprocess %.3f; first batch after %.1f ms (cold workers: %.1f ms); "
      "outputs %s\n",
      r.e2e_over_inprocess, r.first_batch_ms, r.cold_first_batch_ms,
      !r.identical.has_value() ? "not compared (threads differ)"
      : *r.identical           ? "bit-identical"
                               : "DIFFER");
  std::printf(
      "  streaming (trivially fast job): %lld transitions in %.3f s = %.2fM transitions/s "
      "(%lld client batches); the same jobs in-process alone: %.2fM transitions/s\n",
      static_cast<long long>(ro.stream_transitions), r.stream_seconds,
      r.stream_transitions_per_s / 1e6, static_cast<long long>(r.stream_messages),
      r.stream_job_transitions_per_s / 1e6);
  const double per_m = 1e6 / static_cast<double>(ro.stream_transitions);
  std::printf(
      "  streaming CPU per million transitions: workers %.3f s, coordinator %.3f s, client "
      "%.3f s\n",
      r.stream_cpu_seconds_workers * per_m, r.stream_cpu_seconds_coordinator * per_m,
      r.stream_cpu_seconds_client * per_m);
  if (!f.python_dir.empty()) {
    std::printf(
        "  streaming into numpy with the Python client: %.2fM transitions/s (client CPU %.3f s "
        "per million); the C++ client's best of two %.2fM: python_over_cpp %.3f\n",
        r.python_stream_transitions_per_s / 1e6, r.python_stream_cpu_seconds_client * per_m,
        r.cpp_best_stream_transitions_per_s / 1e6, r.python_over_cpp);
  }
  if (f.json) {
    nlohmann::json j = {{"model", r.model},
                        {"workers", ro.workers},
                        {"threads_per_worker", ro.threads},
                        {"num_transitions", ro.num_transitions},
                        {"sampling_steps", ro.sampling_steps},
                        {"repeats", ro.repeats},
                        {"ood_truncation", r.ood_truncation},
                        {"inprocess_seconds", r.inprocess_seconds},
                        {"e2e_seconds", r.e2e_seconds},
                        {"e2e_over_inprocess", r.e2e_over_inprocess},
                        {"first_batch_ms", r.first_batch_ms},
                        {"cold_first_batch_ms", r.cold_first_batch_ms},
                        {"stream_transitions", ro.stream_transitions},
                        {"stream_seconds", r.stream_seconds},
                        {"stream_transitions_per_s", r.stream_transitions_per_s},
                        {"stream_messages", r.stream_messages},
                        {"stream_job_transitions_per_s", r.stream_job_transitions_per_s},
                        {"stream_cpu_seconds_workers", r.stream_cpu_seconds_workers},
                        {"stream_cpu_seconds_coordinator", r.stream_cpu_seconds_coordinator},
                        {"stream_cpu_seconds_client", r.stream_cpu_seconds_client}};
    if (!f.python_dir.empty()) {
      j["python_stream_transitions_per_s"] = r.python_stream_transitions_per_s;
      j["python_stream_cpu_seconds_client"] = r.python_stream_cpu_seconds_client;
      j["cpp_best_stream_transitions_per_s"] = r.cpp_best_stream_transitions_per_s;
      j["python_over_cpp"] = r.python_over_cpp;
    }
    j["identical"] =
        r.identical.has_value() ? nlohmann::json(*r.identical) : nlohmann::json(nullptr);
    std::printf("%s\n", j.dump().c_str());
  }
  if (r.identical.has_value() && !*r.identical) {
    return absl::InternalError("the service's output differs from in-process synthesis");
  }
  return absl::OkStatus();
}

struct AgentFlags {
  AgentBenchOptions options;
  bool json = false;
};

absl::Status RunAgentBench(const AgentFlags& f) {
  const AgentBenchOptions& o = f.options;
  if (o.algo != "td3bc" && o.algo != "iql" && o.algo != "sac") {
    return UsageError("--algo", absl::StrCat("must be td3bc, iql or sac, got '", o.algo, "'"));
  }
  for (auto [flag, value] : {std::pair{"--updates", o.updates}, std::pair{"--batch", o.batch},
                             std::pair{"--hidden", o.hidden}, std::pair{"--obs-dim", o.obs_dim},
                             std::pair{"--action-dim", o.action_dim},
                             std::pair{"--concurrent", static_cast<int64_t>(o.concurrent)}}) {
    if (value < 1) return UsageError(flag, absl::StrCat("must be > 0, got ", value));
  }
  if (o.warmup < 0) return UsageError("--warmup", absl::StrCat("must be >= 0, got ", o.warmup));
  RTDIFF_ASSIGN_OR_RETURN(const AgentBenchResult r, RunAgentBenchmark(o));
  std::printf(
      "agent benchmark: %s, batch %lld, hidden %lld, obs %lld, action %lld, %lld updates "
      "(+%lld warm-up) per agent, 1 compute thread per agent\n",
      o.algo.c_str(), static_cast<long long>(o.batch), static_cast<long long>(o.hidden),
      static_cast<long long>(o.obs_dim), static_cast<long long>(o.action_dim),
      static_cast<long long>(o.updates), static_cast<long long>(o.warmup));
  if (r.untuned_single_updates_per_s > 0) {
    std::printf("  one agent, glibc heap:      %8.1f updates/s\n", r.untuned_single_updates_per_s);
  }
  std::printf("  one agent alone:            %8.1f updates/s (%.2fx with glibc's heap defaults)\n",
              r.single_updates_per_s, r.heap_tuning_speedup);
  for (size_t k = 0; k < r.per_seed_updates_per_s.size(); ++k) {
    std::printf("  %d at once, seed %zu:         %8.1f updates/s\n", o.concurrent, k,
                r.per_seed_updates_per_s[k]);
  }
  std::printf("  %d at once, aggregate:       %8.1f updates/s (%.2fx one alone)\n", o.concurrent,
              r.aggregate_updates_per_s, r.aggregate_over_single);
  if (r.sac_over_td3bc > 0) {
    std::printf(
        "  alternated with TD3+BC:     SAC %.1f, TD3+BC %.1f updates/s: SAC / TD3+BC = %.2f\n",
        r.alternated_sac_updates_per_s, r.reference_td3bc_updates_per_s, r.sac_over_td3bc);
  }
  if (f.json) {
    nlohmann::json j = {{"algo", o.algo},
                        {"batch", o.batch},
                        {"hidden", o.hidden},
                        {"updates", o.updates},
                        {"warmup", o.warmup},
                        {"concurrent", o.concurrent},
                        {"untuned_single_updates_per_s", r.untuned_single_updates_per_s},
                        {"heap_tuning_speedup", r.heap_tuning_speedup},
                        {"single_updates_per_s", r.single_updates_per_s},
                        {"per_seed_updates_per_s", r.per_seed_updates_per_s},
                        {"aggregate_updates_per_s", r.aggregate_updates_per_s},
                        {"aggregate_over_single", r.aggregate_over_single},
                        {"obs_dim", o.obs_dim},
                        {"action_dim", o.action_dim},
                        {"reference_td3bc_updates_per_s", r.reference_td3bc_updates_per_s},
                        {"alternated_sac_updates_per_s", r.alternated_sac_updates_per_s},
                        {"sac_over_td3bc", r.sac_over_td3bc}};
    std::printf("%s\n", j.dump().c_str());
  }
  return absl::OkStatus();
}

struct ReadFlags {
  std::vector<std::string> paths;
  int repeats = 5;
  bool json = false;
};

absl::Status RunReadBench(const ReadFlags& f) {
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<DatasetReadResult> results,
                          RunDatasetReadBenchmark(f.paths, f.repeats));
  nlohmann::json j = nlohmann::json::array();
  for (const DatasetReadResult& r : results) {
    std::printf(
        "%-7s %s: %lld rows in %lld episodes, median %.3f s over %d reads (%.2fx %s), arrays "
        "%.1f MiB, read peak %.1f MiB (%.2fx the arrays)\n",
        r.format.c_str(), r.path.c_str(), static_cast<long long>(r.rows),
        static_cast<long long>(r.episodes), r.median_seconds, f.repeats, r.time_ratio,
        r.baseline.c_str(), r.array_mb, r.peak_mb, r.peak_over_arrays);
    j.push_back({{"path", r.path},
                 {"format", r.format},
                 {"rows", r.rows},
                 {"episodes", r.episodes},
                 {"median_seconds", r.median_seconds},
                 {"baseline", r.baseline},
                 {"time_ratio", r.time_ratio},
                 {"array_mb", r.array_mb},
                 {"peak_mb", r.peak_mb},
                 {"peak_over_arrays", r.peak_over_arrays}});
  }
  if (f.json) std::printf("%s\n", j.dump().c_str());
  return absl::OkStatus();
}

}  // namespace

void RegisterBenchCommands(CLI::App& app, int* exit_code) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks (ratios measured in one run)");
  bench->require_subcommand(1);

  auto f = std::make_shared<SamplerFlags>();
  SamplerBenchOptions& o = f->options;
  CLI::App* sampler = bench->add_subcommand(
      "sampler", "Heun sampler GFLOP/s vs torch::mm at the same shapes (random-init model)");
  sampler->add_option("--width", o.width, "Denoiser width W")->default_val(o.width);
  sampler->add_option("--depth", o.depth, "Residual blocks")->default_val(o.depth);
  sampler->add_option("--batch", o.batch, "Trajectories sampled together")->default_val(o.batch);
  sampler->add_option("--horizon", o.horizon, "Trajectory length L")->default_val(o.horizon);
  sampler->add_option("--steps", o.steps, "Heun steps per timed run")->default_val(o.steps);
  sampler->add_option("--repeats", o.repeats, "Timings per measurement; the best is reported")
      ->default_val(o.repeats);
  sampler->add_option("--seed", o.seed, "Weights, conditions and noise")->default_val(o.seed);
  sampler->add_option("--threads", f->threads, "Compute threads (0 = cores)")->default_val(0);
  sampler
      ->add_option("--torch-threads", f->torch_threads,
                   "Override LibTorch's intra-op threads (0 = as --threads sets them; for "
                   "measuring the thread trap)")
      ->default_val(0);
  sampler->add_flag("--formulations", o.formulations,
                    "Also time alternative formulations of the forward pass");
  sampler->add_flag("--training", o.training, "Also time training steps (loss, backward, AdamW)");
  sampler->add_option("--training-steps", o.training_steps, "Optimiser steps per training repeat")
      ->default_val(o.training_steps);
  sampler->add_flag("--json", f->json, "Print one JSON object on the last line");
  sampler->callback([f, exit_code] { *exit_code = ReportAndExitCode(RunSampler(*f)); });

  auto sf = std::make_shared<ServiceFlags>();
  ServiceBenchOptions& so = sf->options;
  CLI::App* service = bench->add_subcommand(
      "service",
      "In-process synthesis vs the same request through coordinator + workers, and "
      "the streaming path with a trivially fast job");
  service->add_option("--workers", so.workers, "rtdiff-worker processes")->default_val(so.workers);
  service->add_option("--threads", so.threads, "Compute threads per worker (0 = cores / workers)")
      ->default_val(0);
  service->add_option("--model", so.model,
                      "Checkpoint directory (default: an untrained W1024 depth-6 Maze2D model)");
  service
      ->add_option("--num-transitions", so.num_transitions, "Transitions of the compared request")
      ->default_val(so.num_transitions);
  service->add_option("--steps", so.sampling_steps, "Heun steps of the compared request")
      ->default_val(so.sampling_steps);
  service->add_option("--seed", so.seed, "Request seed")->default_val(so.seed);
  service
      ->add_option("--repeats", so.repeats,
                   "In-process and service runs, alternated; the best of each is reported")
      ->default_val(so.repeats);
  service
      ->add_option("--stream-transitions", so.stream_transitions,
                   "Transitions of the streaming run")
      ->default_val(so.stream_transitions);
  service->add_option("--bin-dir", so.bin_dir,
                      "Where rtdiff-coordinator and rtdiff-worker are (default: beside rtdiff), "
                      "e.g. another build's bin/ to compare two versions");
  service->add_flag("--json", sf->json, "Print one JSON object on the last line");
  service->add_option("--python", sf->python_dir,
                      "Also read the streaming run with the Python client from this folder (the "
                      "build's python/), alternated with the C++ client");
  service
      ->add_option("--scale", sf->scale,
                   "Instead: the capacity of one coordinator, a fresh cluster of each of these "
                   "worker counts (e.g. 1,2,4,8,16,32,64) serving tiny jobs")
      ->delimiter(',');
  service->add_option("--scale-jobs", sf->scale_jobs, "Jobs per --scale point")
      ->default_val(sf->scale_jobs);
  service->add_flag("--scale-default-model", sf->scale_default_model,
                    "--scale with the default model's jobs (untrained W1024 depth 6) instead of "
                    "tiny ones");
  service->add_option("--scale-steps", sf->scale_steps, "Heun steps of the --scale jobs")
      ->default_val(sf->scale_steps);
  service
      ->add_option("--scale-states-per-job", sf->scale_states_per_job,
                   "K of the --scale jobs (8 noises and 32 steps each)")
      ->default_val(sf->scale_states_per_job);
  sf->load.trainers = 0;  // off unless --load
  service
      ->add_option("--load", sf->load.trainers,
                   "Instead: this many concurrent trainers streaming at once, for each "
                   "--load-transitions N, on one coordinator (its RSS sampled)")
      ->check(CLI::Range(1, 4096));
  service->add_option("--load-slow", sf->load.slow_readers, "Of them, slow readers")
      ->default_val(sf->load.slow_readers);
  service
      ->add_option("--load-slow-rate", sf->load.slow_reader_rate,
                   "Transitions per second a slow reader takes at most")
      ->default_val(sf->load.slow_reader_rate);
  service->add_option("--load-workers", sf->load.workers, "Workers (one slot, one thread each)")
      ->default_val(sf->load.workers);
  service
      ->add_option("--load-transitions", sf->load.transitions,
                   "Transitions per request, one run each, in order (default 10000,1000000)")
      ->delimiter(',');
  service
      ->add_option("--load-request-buffer-mb", sf->load_request_buffer_mb,
                   "The coordinator's --request-buffer-mb (0 = its default)")
      ->default_val(0);
  service
      ->add_option("--load-buffer-mb", sf->load_buffer_mb,
                   "The coordinator's --buffer-mb (0 = its default)")
      ->default_val(0);
  service->callback([sf, exit_code] { *exit_code = ReportAndExitCode(RunService(*sf)); });

  auto rf = std::make_shared<ReadFlags>();
  CLI::App* read = bench->add_subcommand(
      "read", "Dataset read time and peak memory per format, interleaved (ratios vs the first)");
  read->add_option("paths", rf->paths, "Datasets: D4RL HDF5, Minari directories or ids, .npz")
      ->required();
  read->add_option("--repeats", rf->repeats, "Timed reads per dataset (after one warm-up)")
      ->default_val(rf->repeats);
  read->add_flag("--json", rf->json, "Print one JSON array on the last line");
  read->callback([rf, exit_code] { *exit_code = ReportAndExitCode(RunReadBench(*rf)); });

  auto af = std::make_shared<AgentFlags>();
  AgentBenchOptions& ao = af->options;
  CLI::App* agent = bench->add_subcommand(
      "agent", "TD3+BC / IQL updates per second, one agent alone and several seeds at once");
  agent->add_option("--algo", ao.algo, "td3bc | iql | sac (also times TD3+BC beside it)")
      ->default_val(ao.algo);
  agent->add_option("--obs-dim", ao.obs_dim, "Observation width (Maze2D 4, hopper 11)")
      ->default_val(ao.obs_dim);
  agent->add_option("--action-dim", ao.action_dim, "Action width (Maze2D 2, hopper 3)")
      ->default_val(ao.action_dim);
  agent->add_option("--updates", ao.updates, "Timed updates per agent")->default_val(ao.updates);
  agent->add_option("--warmup", ao.warmup, "Untimed updates per agent first")
      ->default_val(ao.warmup);
  agent->add_option("--batch", ao.batch, "Batch size")->default_val(ao.batch);
  agent->add_option("--hidden", ao.hidden, "Hidden width of every network")->default_val(ao.hidden);
  agent->add_option("--concurrent", ao.concurrent, "Agents (seeds) training at once")
      ->default_val(ao.concurrent);
  agent->add_flag("--json", af->json, "Print one JSON object on the last line");
  agent->callback([af, exit_code] { *exit_code = ReportAndExitCode(RunAgentBench(*af)); });
}

}  // namespace rtdiff::cli
