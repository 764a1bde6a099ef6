#include "client/bench/agent_benchmark.h"

#include <chrono>
#include <functional>
#include <memory>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/rl/offline_agent.h"
#include "client/rl/replay_buffer.h"
#include "client/rl/sac_agent.h"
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

absl::StatusOr<std::unique_ptr<OfflineAgent>> MakeOffline(const AgentBenchOptions& o,
                                                          AgentAlgo algo, uint64_t seed);

// Runs warmup + updates on one agent; returns the timed updates' rate. `algo` "sac" or an
// offline one.
absl::StatusOr<double> TrainOne(const AgentBenchOptions& o, const std::string& algo_name,
                                uint64_t seed, const MixedReplay& replay) {
  std::function<void(const TransitionSample&)> update;
  std::unique_ptr<OfflineAgent> offline;
  std::unique_ptr<SacAgent> sac;
  if (algo_name == "sac") {
    SacOptions so;
    so.obs_dim = o.obs_dim;
    so.action_dim = o.action_dim;
    so.hidden = o.hidden;
    so.seed = seed;
    RTDIFF_ASSIGN_OR_RETURN(sac, SacAgent::Create(so));
    update = [&sac](const TransitionSample& b) { sac->Update(b); };
  } else {
    RTDIFF_ASSIGN_OR_RETURN(const AgentAlgo algo, ParseAgentAlgo(algo_name));
    RTDIFF_ASSIGN_OR_RETURN(offline, MakeOffline(o, algo, seed));
    update = [&offline](const TransitionSample& b) { offline->Update(b); };
  }
  Rng rng(MixSeed(seed, 11));
  TransitionSample batch;
  for (int64_t i = 0; i < o.warmup; ++i) {
    RTDIFF_RETURN_IF_ERROR(replay.Sample(rng, &batch));
    update(batch);
  }
  const Clock::time_point start = Clock::now();
  for (int64_t i = 0; i < o.updates; ++i) {
    RTDIFF_RETURN_IF_ERROR(replay.Sample(rng, &batch));
    update(batch);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return static_cast<double>(o.updates) / seconds;
}

absl::StatusOr<std::unique_ptr<OfflineAgent>> MakeOffline(const AgentBenchOptions& o,
                                                          AgentAlgo algo, uint64_t seed) {
  AgentOptions ao;
  ao.algo = algo;
  ao.obs_dim = o.obs_dim;
  ao.action_dim = o.action_dim;
  ao.hidden = o.hidden;
  ao.seed = seed;
  ao.total_updates = o.warmup + o.updates;
  return CreateOfflineAgent(ao);
}

}  // namespace

absl::StatusOr<AgentBenchResult> RunAgentBenchmark(const AgentBenchOptions& o) {
  if (o.algo != "sac") RTDIFF_RETURN_IF_ERROR(ParseAgentAlgo(o.algo).status());
  const std::string algo = o.algo;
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
  if (algo == "sac") {
    for (int round = 0; round < 2; ++round) {
      RTDIFF_ASSIGN_OR_RETURN(const double td3, TrainOne(o, "td3bc", 0, *fixture.replay));
      RTDIFF_ASSIGN_OR_RETURN(const double sac, TrainOne(o, "sac", 0, *fixture.replay));
      result.reference_td3bc_updates_per_s = std::max(result.reference_td3bc_updates_per_s, td3);
      result.alternated_sac_updates_per_s = std::max(result.alternated_sac_updates_per_s, sac);
    }
    result.sac_over_td3bc =
        result.alternated_sac_updates_per_s / result.reference_td3bc_updates_per_s;
  }
  return result;
}

}  // namespace rtdiff
