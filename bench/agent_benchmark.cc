#include "bench/agent_benchmark.h"

#include <chrono>
#include <memory>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/rl/offline_agent.h"
#include "client/rl/replay_buffer.h"
#include "common/base/heap_tuning.h"
#include "common/base/status_macros.h"
#include "common/runtime/compute_threads.h"

namespace rtdiff {
namespace {

using Clock = std::chrono::steady_clock;

TransitionBatch RandomTransitions(int64_t rows, int64_t obs_dim, int64_t action_dim, Rng& rng) {
  TransitionBatch t;
  t.observations = FloatMatrix(rows, obs_dim);
  t.next_observations = FloatMatrix(rows, obs_dim);
  t.actions = FloatMatrix(rows, action_dim);
  for (float& v : t.observations.data) v = static_cast<float>(rng.Normal());
  for (float& v : t.next_observations.data) v = static_cast<float>(rng.Normal());
  for (float& v : t.actions.data) v = static_cast<float>(rng.Uniform(-1, 1));
  for (int64_t i = 0; i < rows; ++i) t.rewards.push_back(rng.Uniform() < 0.1 ? 1.0f : 0.0f);
  t.terminals.assign(static_cast<size_t>(rows), 0);
  t.timeouts.assign(static_cast<size_t>(rows), 0);
  return t;
}

struct Fixture {
  std::unique_ptr<TransitionStore> real, synthetic;
  std::unique_ptr<MixedReplay> replay;
};

absl::StatusOr<Fixture> MakeFixture(const AgentBenchOptions& o) {
  Rng rng(7);
  Fixture f;
  f.real =
      std::make_unique<TransitionStore>(o.obs_dim, o.action_dim, StateStats::Identity(o.obs_dim));
  f.synthetic =
      std::make_unique<TransitionStore>(o.obs_dim, o.action_dim, StateStats::Identity(o.obs_dim));
  RTDIFF_RETURN_IF_ERROR(f.real->Append(RandomTransitions(20000, o.obs_dim, o.action_dim, rng)));
  RTDIFF_RETURN_IF_ERROR(
      f.synthetic->Append(RandomTransitions(20000, o.obs_dim, o.action_dim, rng)));
  RTDIFF_ASSIGN_OR_RETURN(MixedReplay replay,
                          MixedReplay::Create(f.real.get(), f.synthetic.get(), 0.5, o.batch));
  f.replay = std::make_unique<MixedReplay>(replay);
  return f;
}

// Runs warmup + updates on one agent; returns the timed updates' rate.
absl::StatusOr<double> TrainOne(const AgentBenchOptions& o, AgentAlgo algo, uint64_t seed,
                                const MixedReplay& replay) {
  AgentOptions ao;
  ao.algo = algo;
  ao.obs_dim = o.obs_dim;
  ao.action_dim = o.action_dim;
  ao.hidden = o.hidden;
  ao.seed = seed;
  ao.total_updates = o.warmup + o.updates;
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<OfflineAgent> agent, CreateOfflineAgent(ao));
  Rng rng(MixSeed(seed, 11));
  TransitionSample batch;
  for (int64_t i = 0; i < o.warmup; ++i) {
    RTDIFF_RETURN_IF_ERROR(replay.Sample(rng, &batch));
    agent->Update(batch);
  }
  const Clock::time_point start = Clock::now();
  for (int64_t i = 0; i < o.updates; ++i) {
    RTDIFF_RETURN_IF_ERROR(replay.Sample(rng, &batch));
    agent->Update(batch);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return static_cast<double>(o.updates) / seconds;
}

}  // namespace

absl::StatusOr<AgentBenchResult> RunAgentBenchmark(const AgentBenchOptions& o) {
  RTDIFF_ASSIGN_OR_RETURN(const AgentAlgo algo, ParseAgentAlgo(o.algo));
  auto bad = [](const char* name, int64_t v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be >= 1, got ", v));
  };
  if (o.updates < 1) return bad("updates", o.updates);
  if (o.warmup < 0) return bad("warmup", o.warmup);
  if (o.batch < 1) return bad("batch", o.batch);
  if (o.hidden < 1) return bad("hidden", o.hidden);
  if (o.concurrent < 1) return bad("concurrent", o.concurrent);
  RTDIFF_RETURN_IF_ERROR(ConfigureComputeThreads(1));
  RTDIFF_ASSIGN_OR_RETURN(Fixture fixture, MakeFixture(o));

  AgentBenchResult result;
  result.options = o;
  static bool heap_tuned = false;  // mallopt cannot be undone: measure the defaults once, first
  if (!heap_tuned) {
    RTDIFF_ASSIGN_OR_RETURN(result.untuned_single_updates_per_s,
                            TrainOne(o, algo, 0, *fixture.replay));
    KeepLargeBuffersInHeap();  // every update frees and reallocates 0.25-0.5 MiB tensors
    heap_tuned = true;
  }
  RTDIFF_ASSIGN_OR_RETURN(result.single_updates_per_s, TrainOne(o, algo, 0, *fixture.replay));
  if (result.untuned_single_updates_per_s > 0) {
    result.heap_tuning_speedup = result.single_updates_per_s / result.untuned_single_updates_per_s;
  }

  std::vector<absl::StatusOr<double>> rates(static_cast<size_t>(o.concurrent), 0.0);
  std::vector<std::thread> threads;
  const Clock::time_point start = Clock::now();
  for (int k = 0; k < o.concurrent; ++k) {
    threads.emplace_back([&, k] {
      rates[static_cast<size_t>(k)] = TrainOne(o, algo, static_cast<uint64_t>(k), *fixture.replay);
    });
  }
  for (std::thread& t : threads) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  for (const absl::StatusOr<double>& r : rates) {
    if (!r.ok()) return r.status();
    result.per_seed_updates_per_s.push_back(*r);
  }
  // The wall time includes each agent's warm-up; count those updates too.
  result.aggregate_updates_per_s =
      static_cast<double>(o.concurrent) * static_cast<double>(o.updates + o.warmup) / wall;
  result.aggregate_over_single = result.aggregate_updates_per_s / result.single_updates_per_s;
  return result;
}

}  // namespace rtdiff
