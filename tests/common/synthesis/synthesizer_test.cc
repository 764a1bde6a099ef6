#include "common/synthesis/synthesizer.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/base/rng.h"
#include "common/synthesis/job_contract.h"

namespace rtdiff {
namespace {

// Structural tests on an untrained (randomly initialised) model: the job contract does not depend
// on sample quality. OOD truncation runs with a real detector fitted on the pool's distribution
// (OodTruncation* below); its separation quality is measured in tests/common/ood/.
class SynthesizerTest : public ::testing::Test {
 protected:
  static constexpr int64_t kObs = 4, kAct = 2, kHorizon = 4;

  std::shared_ptr<const DiffusionModel> MakeModel(Direction direction,
                                                  const std::string& env_name = "test-env") {
    ModelSpec spec;
    spec.env_name = env_name;
    spec.layout = {direction, kObs, kAct, direction == Direction::kTransition ? 0 : kHorizon};
    spec.net.width = 32;
    spec.net.depth = 1;
    NormalizerStats stats;
    stats.obs_mean.assign(kObs, 0.5f);
    stats.obs_std.assign(kObs, 2.0f);
    stats.action_mean.assign(kAct, 0.0f);
    stats.action_std.assign(kAct, 1.0f);
    stats.delta_mean.assign(kObs, 0.0f);
    stats.delta_std.assign(kObs, 0.2f);
    stats.reward_std = 1.0f;
    stats.terminal_std = 0.5f;
    auto model = DiffusionModel::Create(spec, stats, 1);
    EXPECT_TRUE(model.ok()) << model.status();
    return std::shared_ptr<const DiffusionModel>(std::move(model).value());
  }

  static std::shared_ptr<const StatePool> MakePool(bool all_terminal) {
    auto pool = std::make_shared<StatePool>();
    pool->states = FloatMatrix(50, kObs);
    Rng rng(9);
    for (float& v : pool->states.data) v = static_cast<float>(rng.Normal());
    pool->terminal.assign(50, all_terminal ? 1 : 0);
    return pool;
  }

  std::unique_ptr<Synthesizer> Make(Direction direction = Direction::kReverse,
                                    bool terminal_pool = false, bool noise_control = true) {
    SynthesisOptions options;
    options.sampling_steps = 4;
    options.ood_truncation = false;
    options.noise_control = noise_control;
    options.states_per_job = 3;
    options.noises_per_state = 2;
    auto s = Synthesizer::Create(MakeModel(direction), nullptr, MakePool(terminal_pool), options);
    EXPECT_TRUE(s.ok()) << s.status();
    return std::move(s).value();
  }
};

TEST_F(SynthesizerTest, ProducesExactlyNTransitions) {
  auto synth = Make();
  for (int64_t n : {1, 3, 4, 5, 24, 25, 100}) {
    auto batch = synth->Synthesize(n, 7, nullptr, nullptr);
    ASSERT_TRUE(batch.ok()) << batch.status();
    EXPECT_EQ(batch->size(), n);
    int64_t total = 0, ends = 0;
    for (const auto& t : batch->trajectories) {
      EXPECT_EQ(t.first_transition, total);
      total += t.length;
    }
    for (uint8_t m : batch->timeouts) ends += m;
    EXPECT_EQ(total, n);
    EXPECT_EQ(ends, static_cast<int64_t>(batch->trajectories.size()));
    EXPECT_EQ(batch->rewards.size(), static_cast<size_t>(n));
  }
}

TEST_F(SynthesizerTest, JobAloneEqualsTheSameJobInsideARequest) {
  auto synth = Make();
  // 3 states × 2 noises × 4 transitions = 24 per job: 60 transitions span jobs 0, 1, 2.
  auto run = synth->Synthesize(60, 11, nullptr, nullptr);
  ASSERT_TRUE(run.ok());
  auto job1 = synth->RunJob(11, 1, nullptr);
  ASSERT_TRUE(job1.ok());
  ASSERT_EQ(job1->size(), 24);
  const int64_t offset = 24;
  for (int64_t t = 0; t < 24; ++t) {
    for (int64_t c = 0; c < kObs; ++c) {
      ASSERT_EQ(run->observations.at(offset + t, c), job1->observations.at(t, c));
      ASSERT_EQ(run->next_observations.at(offset + t, c), job1->next_observations.at(t, c));
    }
    ASSERT_EQ(run->rewards[offset + t], job1->rewards[t]);
  }
  EXPECT_EQ(run->trajectories[6].job, 1);
  EXPECT_EQ(run->trajectories[6].job_seed, JobSeed(11, 1));
  // Another request seed gives other data.
  auto other = synth->RunJob(12, 1, nullptr);
  ASSERT_TRUE(other.ok());
  EXPECT_NE(other->observations.data, job1->observations.data);
}

TEST_F(SynthesizerTest, ReverseTrajectoriesChainIntoTheirDatasetState) {
  auto synth = Make();
  auto pool = MakePool(false);
  auto job = synth->RunJob(3, 0, nullptr);
  ASSERT_TRUE(job.ok());
  for (const auto& t : job->trajectories) {
    ASSERT_EQ(t.length, kHorizon);
    for (int64_t k = 0; k + 1 < t.length; ++k) {
      for (int64_t c = 0; c < kObs; ++c) {
        ASSERT_EQ(job->next_observations.at(t.first_transition + k, c),
                  job->observations.at(t.first_transition + k + 1, c));
      }
    }
    // The last transition ends exactly at s0, a state of the pool.
    const int64_t last = t.first_transition + t.length - 1;
    bool in_pool = false;
    for (int64_t r = 0; r < pool->states.rows && !in_pool; ++r) {
      bool same = true;
      for (int64_t c = 0; c < kObs; ++c)
        same &= pool->states.at(r, c) == job->next_observations.at(last, c);
      in_pool = same;
    }
    EXPECT_TRUE(in_pool);
  }
}

TEST_F(SynthesizerTest, OnlyTheTransitionIntoATerminalStateIsTerminal) {
  auto terminal = Make(Direction::kReverse, /*terminal_pool=*/true);
  auto job = terminal->RunJob(5, 0, nullptr);
  ASSERT_TRUE(job.ok());
  for (const auto& t : job->trajectories) {
    for (int64_t k = 0; k < t.length; ++k) {
      const bool last = k + 1 == t.length;
      EXPECT_EQ(job->terminals[t.first_transition + k], last ? 1 : 0);
      EXPECT_EQ(job->timeouts[t.first_transition + k], 0);
    }
  }
  auto plain = Make(Direction::kReverse, /*terminal_pool=*/false);
  auto job2 = plain->RunJob(5, 0, nullptr);
  ASSERT_TRUE(job2.ok());
  for (uint8_t v : job2->terminals) EXPECT_EQ(v, 0);
}

TEST_F(SynthesizerTest, ForwardAndTransitionDirectionsMapTheirSamples) {
  auto forward = Make(Direction::kForward);
  auto job = forward->RunJob(1, 0, nullptr);
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->size(), 3 * 2 * kHorizon);
  // Forward trajectories start at s0: the first transition's obs is a pool state.
  auto pool = MakePool(false);
  const int64_t first = job->trajectories[0].first_transition;
  bool in_pool = false;
  for (int64_t r = 0; r < pool->states.rows; ++r) {
    in_pool |= pool->states.at(r, 0) == job->observations.at(first, 0) &&
               pool->states.at(r, 1) == job->observations.at(first, 1);
  }
  EXPECT_TRUE(in_pool);
  auto transition = Make(Direction::kTransition);
  auto rows = transition->RunJob(1, 0, nullptr);
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->size(), 6);
  for (const auto& t : rows->trajectories) EXPECT_EQ(t.length, 1);
}

TEST_F(SynthesizerTest, NoiseControlChangesTheSamples) {
  auto on = Make(Direction::kReverse, false, true)->RunJob(2, 0, nullptr);
  auto off = Make(Direction::kReverse, false, false)->RunJob(2, 0, nullptr);
  ASSERT_TRUE(on.ok() && off.ok());
  EXPECT_NE(on->observations.data, off->observations.data);
}

TEST_F(SynthesizerTest, EnvRewardsReplaceTheModelsRewardsWithTheEnvRewardOfEachObservation) {
  SynthesisOptions options;
  options.sampling_steps = 4;
  options.ood_truncation = false;
  options.states_per_job = 3;
  options.noises_per_state = 2;
  auto model_rewards = Synthesizer::Create(MakeModel(Direction::kReverse, "maze2d-umaze"), nullptr,
                                           MakePool(false), options);
  options.rewards = RewardSource::kEnv;
  auto env_rewards = Synthesizer::Create(MakeModel(Direction::kReverse, "maze2d-umaze"), nullptr,
                                         MakePool(false), options);
  ASSERT_TRUE(model_rewards.ok() && env_rewards.ok()) << env_rewards.status();
  auto a = (*model_rewards)->RunJob(5, 0, nullptr);
  auto b = (*env_rewards)->RunJob(5, 0, nullptr);
  ASSERT_TRUE(a.ok() && b.ok());
  // Same states and actions; only the rewards differ, and they are the env's for each s.
  EXPECT_EQ(a->observations.data, b->observations.data);
  EXPECT_EQ(a->next_observations.data, b->next_observations.data);
  const EnvReward reward = *EnvReward::ForEnv("maze2d-umaze");
  for (int64_t r = 0; r < b->size(); ++r) {
    ASSERT_EQ(b->rewards[r], static_cast<float>(reward(b->observations.row(r), b->actions.row(r),
                                                       b->next_observations.row(r))))
        << r;
  }
  EXPECT_NE(a->rewards, b->rewards);

  // An environment without a known reward function is refused when the synthesizer is made.
  auto unknown =
      Synthesizer::Create(MakeModel(Direction::kReverse), nullptr, MakePool(false), options);
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(unknown.status().message().find("rewards = env"), absl::string_view::npos);
  EXPECT_NE(unknown.status().message().find("test-env"), absl::string_view::npos)
      << unknown.status();
  EXPECT_EQ(*ParseRewardSource("env"), RewardSource::kEnv);
  EXPECT_FALSE(ParseRewardSource("simulator").ok());
}

TEST_F(SynthesizerTest, BadOptionsAreRefusedNamingTheField) {
  for (auto [mutate, field] :
       std::vector<std::pair<std::function<void(SynthesisOptions&)>, std::string>>{
           {[](SynthesisOptions& o) { o.dis_m = 0; }, "dis_m"},
           {[](SynthesisOptions& o) { o.noises_per_state = 0; }, "noises_per_state"},
           {[](SynthesisOptions& o) { o.states_per_job = -1; }, "states_per_job"},
           {[](SynthesisOptions& o) { o.sampling_steps = -2; }, "steps"}}) {
    SynthesisOptions options;
    options.ood_truncation = false;
    mutate(options);
    auto s = Synthesizer::Create(MakeModel(Direction::kReverse), nullptr, MakePool(false), options);
    ASSERT_FALSE(s.ok()) << field;
    EXPECT_NE(s.status().message().find(field), std::string::npos) << s.status().message();
  }
  SynthesisOptions ood_without_detector;
  auto s = Synthesizer::Create(MakeModel(Direction::kReverse), nullptr, MakePool(false),
                               ood_without_detector);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  auto synth = Make();
  EXPECT_EQ(synth->Synthesize(0, 1, nullptr, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::atomic<bool> cancel{true};
  EXPECT_EQ(synth->RunJob(1, 0, &cancel).status().code(), absl::StatusCode::kCancelled);
}

// A detector fitted on 2000 states drawn like the pool's (N(0, 1) per dimension).
std::shared_ptr<const OodDetector> FitNormalDetector() {
  Dataset d;
  const int64_t n = 2000;
  d.observations = FloatMatrix(n, 4);  // the fixture's kObs
  d.actions = FloatMatrix(n, 2);
  Rng rng(5);
  for (float& v : d.observations.data) v = static_cast<float>(rng.Normal());
  d.rewards.assign(n, 0.0f);
  d.terminals.assign(n, 0);
  d.timeouts.assign(n, 0);
  OodOptions o;
  o.clusters = 4;
  auto detector = OodDetector::Fit(d, o);
  EXPECT_TRUE(detector.ok()) << detector.status();
  return std::shared_ptr<const OodDetector>(std::move(detector).value());
}

TEST_F(SynthesizerTest, OodTruncationCutsEachTrajectoryAtItsFirstStateBeyondDisM) {
  const std::shared_ptr<const OodDetector> detector = FitNormalDetector();
  SynthesisOptions options;
  options.sampling_steps = 4;
  options.dis_m = 1.0;
  options.states_per_job = 8;
  options.noises_per_state = 4;
  auto synth =
      Synthesizer::Create(MakeModel(Direction::kReverse), detector, MakePool(false), options);
  ASSERT_TRUE(synth.ok()) << synth.status();
  auto batch = (*synth)->RunJob(/*job_seed=*/3, /*job_index=*/0, nullptr);
  ASSERT_TRUE(batch.ok()) << batch.status();
  int64_t cut = 0, whole = 0;
  for (const TrajectoryRecord& t : batch->trajectories) {
    if (t.cut_distance >= 0) {
      ++cut;
      EXPECT_GT(t.cut_distance, options.dis_m);
      EXPECT_LT(t.length, kHorizon);
    } else {
      ++whole;
      EXPECT_EQ(t.length, kHorizon);
    }
    // Every generated state kept (reverse: each transition's s; its s' is the next one kept, or
    // the dataset state s0) is within dis_M.
    for (int64_t i = 0; i < t.length; ++i) {
      const double d =
          detector->NormalizedDistance(batch->observations.row(t.first_transition + i));
      EXPECT_LE(d, options.dis_m) << "trajectory state " << i << " of " << t.length;
    }
  }
  EXPECT_GT(cut, 0) << "an untrained model's states wander out of N(0, 1): some must be cut";
  EXPECT_EQ(cut + whole, 32);

  // Off, nothing is cut and every trajectory has the full horizon.
  options.ood_truncation = false;
  auto off =
      Synthesizer::Create(MakeModel(Direction::kReverse), detector, MakePool(false), options);
  ASSERT_TRUE(off.ok()) << off.status();
  auto all = (*off)->RunJob(3, 0, nullptr);
  ASSERT_TRUE(all.ok()) << all.status();
  for (const TrajectoryRecord& t : all->trajectories) {
    EXPECT_EQ(t.length, kHorizon);
    EXPECT_EQ(t.cut_distance, -1.0f);
  }
}

TEST_F(SynthesizerTest, OodTruncationDropsTransitionsWhoseStateOrNextStateIsBeyondDisM) {
  const std::shared_ptr<const OodDetector> detector = FitNormalDetector();
  SynthesisOptions options;
  options.sampling_steps = 4;
  options.dis_m = 1.0;
  options.states_per_job = 16;
  options.noises_per_state = 4;
  auto synth = Synthesizer::Create(MakeModel(Direction::kTransition), detector, nullptr, options);
  ASSERT_TRUE(synth.ok()) << synth.status();
  auto batch = (*synth)->RunJob(3, 0, nullptr);
  ASSERT_TRUE(batch.ok()) << batch.status();
  int64_t dropped = 0;
  for (const TrajectoryRecord& t : batch->trajectories) {
    if (t.length == 0) {
      ++dropped;
      EXPECT_GT(t.cut_distance, options.dis_m);
      continue;
    }
    EXPECT_EQ(t.length, 1);
    EXPECT_LE(detector->NormalizedDistance(batch->observations.row(t.first_transition)),
              options.dis_m);
    EXPECT_LE(detector->NormalizedDistance(batch->next_observations.row(t.first_transition)),
              options.dis_m);
  }
  EXPECT_GT(dropped, 0);
}

}  // namespace
}  // namespace rtdiff
