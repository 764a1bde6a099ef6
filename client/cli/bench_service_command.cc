#include "client/cli/bench_service_command.h"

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
#include "client/bench/service_benchmark.h"
#include "client/cli/cli_support.h"
#include "client/cli/python_plot.h"
#include "common/base/status_macros.h"

namespace rtdiff::cli {
namespace {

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

}  // namespace

void RegisterServiceBenchCommand(CLI::App& bench, int* exit_code) {
  auto sf = std::make_shared<ServiceFlags>();
  ServiceBenchOptions& so = sf->options;
  CLI::App* service = bench.add_subcommand(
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
}

}  // namespace rtdiff::cli
