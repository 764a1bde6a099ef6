#include "client/cli/bench_commands.h"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/bench/agent_benchmark.h"
#include "client/bench/dataset_read_benchmark.h"
#include "client/bench/sampler_benchmark.h"
#include "client/cli/bench_service_command.h"
#include "client/cli/cli_support.h"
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

  RegisterServiceBenchCommand(*bench, exit_code);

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
