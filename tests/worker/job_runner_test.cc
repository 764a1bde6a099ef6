#include "worker/job_runner.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <thread>

#include "common/synthesis/job_contract.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/scratch_dir.h"
#include "tests/worker/fake_coordinator.h"

namespace rtdiff {
namespace {

// Whether `runner` has a busy slot within 10 s (polled every 5 ms).
bool BecomesBusy(const JobRunner& runner) {
  for (int i = 0; i < 2000; ++i) {
    if (runner.busy_slots() > 0) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

namespace fs = std::filesystem;

// Collects job outcomes delivered on pool threads.
class Outcomes {
 public:
  JobDoneCallback Callback() {
    return [this](const JobSpec& spec, JobOutcome outcome) {
      absl::MutexLock lock(&mu_);
      done_.emplace(spec.job_id, std::move(outcome));
    };
  }
  // The outcome of `job_id`, waiting up to `timeout` for it.
  std::optional<JobOutcome> Wait(const std::string& job_id, absl::Duration timeout) {
    absl::MutexLock lock(&mu_);
    auto has = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return done_.count(job_id) > 0; };
    if (!mu_.AwaitWithTimeout(absl::Condition(&has), timeout)) return std::nullopt;
    return done_.at(job_id);
  }
  bool Has(const std::string& job_id) {
    absl::MutexLock lock(&mu_);
    return done_.count(job_id) > 0;
  }

 private:
  absl::Mutex mu_;
  std::map<std::string, JobOutcome> done_ ABSL_GUARDED_BY(mu_);
};

void ExpectSameBatch(const TransitionBatch& a, const TransitionBatch& b) {
  EXPECT_EQ(a.observations.data, b.observations.data);
  EXPECT_EQ(a.actions.data, b.actions.data);
  EXPECT_EQ(a.next_observations.data, b.next_observations.data);
  EXPECT_EQ(a.rewards, b.rewards);
  EXPECT_EQ(a.terminals, b.terminals);
  EXPECT_EQ(a.timeouts, b.timeouts);
  ASSERT_EQ(a.trajectories.size(), b.trajectories.size());
  for (size_t i = 0; i < a.trajectories.size(); ++i) {
    EXPECT_EQ(a.trajectories[i].job_seed, b.trajectories[i].job_seed);
    EXPECT_EQ(a.trajectories[i].state_index, b.trajectories[i].state_index);
    EXPECT_EQ(a.trajectories[i].length, b.trajectories[i].length);
    EXPECT_EQ(a.trajectories[i].first_transition, b.trajectories[i].first_transition);
  }
}

class JobRunnerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_.path() / "ckpt";
    ASSERT_TRUE(testing::MakeTinyCheckpoint(dir_.string()).ok());
    options_.ood_truncation = false;
    options_.states_per_job = 3;
    options_.noises_per_state = 2;
    options_.sampling_steps = 6;
    auto metrics = WorkerMetrics::Create("");
    ASSERT_TRUE(metrics.ok());
    metrics_ = std::move(metrics).value();
  }

  std::shared_ptr<const Synthesizer> MakeSynth(const SynthesisOptions& options) {
    auto checkpoint = LoadCheckpoint(dir_.string());
    EXPECT_TRUE(checkpoint.ok()) << checkpoint.status();
    auto synth = MakeSynthesizer(std::move(checkpoint).value(), options);
    EXPECT_TRUE(synth.ok()) << synth.status();
    return std::shared_ptr<const Synthesizer>(std::move(synth).value());
  }

  std::unique_ptr<JobRunner> MakeRunner(int slots, SynthesizerSource source = nullptr) {
    if (!source) {
      source = [this](const JobSpec& spec) -> absl::StatusOr<std::shared_ptr<const Synthesizer>> {
        return MakeSynth(spec.options);
      };
    }
    JobRunner::Options options;
    options.slots = slots;
    options.metrics = metrics_.get();
    auto runner = JobRunner::Create(options, std::move(source));
    EXPECT_TRUE(runner.ok()) << runner.status();
    return std::move(runner).value();
  }

  JobSpec Spec(const std::string& id, int64_t job_index, uint64_t seed = 42) const {
    JobSpec spec;
    spec.job_id = id;
    spec.request_id = "req";
    spec.job_index = job_index;
    spec.request_seed = seed;
    spec.model = "tiny@1";
    spec.options = options_;
    return spec;
  }

  testing::ScratchDir scratch_{"job_runner_test"};  // first: outlives what uses its files
  fs::path dir_;
  SynthesisOptions options_;
  std::unique_ptr<WorkerMetrics> metrics_;
};

TEST_F(JobRunnerTest, ResultsEqualSynthesizerRunJobBitForBit) {
  auto runner = MakeRunner(/*slots=*/2);
  Outcomes outcomes;
  for (int64_t j = 0; j < 4; ++j) {
    ASSERT_TRUE(runner->Submit(Spec("job" + std::to_string(j), j), outcomes.Callback()).ok());
  }
  auto direct = MakeSynth(options_);
  for (int64_t j = 0; j < 4; ++j) {
    std::optional<JobOutcome> outcome = outcomes.Wait("job" + std::to_string(j), absl::Seconds(60));
    ASSERT_TRUE(outcome.has_value());
    ASSERT_TRUE(outcome->batch.ok()) << outcome->batch.status();
    EXPECT_EQ(outcome->sampler_steps, 6);
    absl::StatusOr<TransitionBatch> expected = direct->RunJob(42, j, nullptr);
    ASSERT_TRUE(expected.ok());
    ASSERT_GT(expected->size(), 0);
    ExpectSameBatch(*outcome->batch, *expected);
  }
}

TEST_F(JobRunnerTest, ExplicitStatesRunTheJobsSliceWithTheJobSeed) {
  // Five request states, K = 3: job 3 takes rows 9, 10, 11 mod 5 = 4, 0, 1.
  JobSpec spec = Spec("explicit", 3, 7);
  spec.initial_states = FloatMatrix(5, 4);
  for (size_t i = 0; i < spec.initial_states.data.size(); ++i) {
    spec.initial_states.data[i] = 0.25f * static_cast<float>(i) - 2.0f;
  }
  spec.initial_terminal = {0, 1, 0, 0, 1};
  auto runner = MakeRunner(1);
  Outcomes outcomes;
  ASSERT_TRUE(runner->Submit(spec, outcomes.Callback()).ok());
  std::optional<JobOutcome> outcome = outcomes.Wait("explicit", absl::Seconds(60));
  ASSERT_TRUE(outcome.has_value());
  ASSERT_TRUE(outcome->batch.ok()) << outcome->batch.status();

  FloatMatrix states(3, 4);
  const int rows[] = {4, 0, 1};
  for (int i = 0; i < 3; ++i) {
    std::copy_n(spec.initial_states.row(rows[i]), 4, states.row(i));
  }
  auto expected =
      MakeSynth(options_)->RunJobFromStates(JobSeed(7, 3), 3, states, {1, 0, 1}, nullptr);
  ASSERT_TRUE(expected.ok()) << expected.status();
  ExpectSameBatch(*outcome->batch, *expected);
}

TEST_F(JobRunnerTest, SelectJobStatesWrapsAroundTheStates) {
  struct Case {
    int64_t rows, k, job_index;
    std::vector<int64_t> expected_rows;
  };
  for (const Case& c : std::vector<Case>{{5, 3, 0, {0, 1, 2}},
                                         {5, 3, 1, {3, 4, 0}},
                                         {5, 3, 3, {4, 0, 1}},
                                         {3, 3, 7, {0, 1, 2}},  // exactly this job's K rows
                                         {2, 5, 1, {1, 0, 1, 0, 1}}}) {
    JobSpec spec = Spec("s", c.job_index);
    spec.options.states_per_job = c.k;
    spec.initial_states = FloatMatrix(c.rows, 1);
    for (int64_t r = 0; r < c.rows; ++r) spec.initial_states.at(r, 0) = static_cast<float>(r);
    FloatMatrix states;
    std::vector<uint8_t> terminal;
    ASSERT_TRUE(SelectJobStates(spec, &states, &terminal).ok());
    ASSERT_EQ(states.rows, c.k);
    for (int64_t i = 0; i < c.k; ++i) {
      EXPECT_EQ(states.at(i, 0), static_cast<float>(c.expected_rows[i]))
          << "rows " << c.rows << " k " << c.k << " job " << c.job_index << " i " << i;
    }
  }
  JobSpec bad = Spec("bad", 0);
  bad.initial_states = FloatMatrix(4, 2);
  bad.initial_terminal = {0, 1};
  FloatMatrix states;
  std::vector<uint8_t> terminal;
  EXPECT_EQ(SelectJobStates(bad, &states, &terminal).code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(JobRunnerTest, CancelledJobStopsWithinOneSamplingStep) {
  // Calibrate: a job of 200 steps, to size one that would run for about a minute.
  SynthesisOptions calibration = options_;
  calibration.sampling_steps = 200;
  auto synth = MakeSynth(calibration);
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(synth->RunJob(1, 0, nullptr).ok());
  const double per_step =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 200;
  const int64_t steps =
      std::clamp<int64_t>(static_cast<int64_t>(60.0 / std::max(per_step, 1e-9)), 20000, 5000000);
  const double full_seconds = per_step * static_cast<double>(steps);

  auto runner = MakeRunner(1);
  Outcomes outcomes;
  JobSpec spec = Spec("long", 0);
  spec.options.sampling_steps = steps;
  ASSERT_TRUE(runner->Submit(spec, outcomes.Callback()).ok());
  ASSERT_TRUE(BecomesBusy(*runner)) << "no job started within 10 s";
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // well into sampling
  ASSERT_FALSE(outcomes.Has("long"));
  const auto cancelled_at = std::chrono::steady_clock::now();
  EXPECT_TRUE(runner->Cancel("long"));
  std::optional<JobOutcome> outcome = outcomes.Wait("long", absl::Seconds(30));
  ASSERT_TRUE(outcome.has_value());
  const double stop_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - cancelled_at).count();
  EXPECT_EQ(outcome->batch.status().code(), absl::StatusCode::kCancelled);
  // Generous bounds: one step takes ~per_step; the whole job would take ~full_seconds.
  EXPECT_LT(stop_seconds, std::min(5.0, full_seconds / 4)) << "per step " << per_step << " s";
  EXPECT_EQ(runner->busy_slots(), 0);
  EXPECT_FALSE(runner->Cancel("long"));  // gone once completed
}

TEST_F(JobRunnerTest, JobCancelledBeforeItStartsCompletesAtOnce) {
  auto runner = MakeRunner(1);
  Outcomes outcomes;
  JobSpec blocker = Spec("blocker", 0);
  blocker.options.sampling_steps = 5000000;
  ASSERT_TRUE(runner->Submit(blocker, outcomes.Callback()).ok());
  ASSERT_TRUE(BecomesBusy(*runner)) << "no job started within 10 s";
  ASSERT_TRUE(runner->Submit(Spec("queued", 1), outcomes.Callback()).ok());
  EXPECT_TRUE(runner->Cancel("queued"));
  EXPECT_TRUE(outcomes.Has("queued"));  // completed by Cancel itself
  EXPECT_EQ(outcomes.Wait("queued", absl::ZeroDuration())->batch.status().code(),
            absl::StatusCode::kCancelled);
  EXPECT_FALSE(outcomes.Has("blocker"));
  runner->CancelAll();
  EXPECT_TRUE(runner->WaitIdle(absl::Seconds(30)));
  EXPECT_EQ(outcomes.Wait("blocker", absl::Seconds(1))->batch.status().code(),
            absl::StatusCode::kCancelled);
}

TEST_F(JobRunnerTest, ProgressListsHeldJobsAndGrowsWithEveryStep) {
  auto runner = MakeRunner(1);
  Outcomes outcomes;
  JobSpec running = Spec("running", 0);
  running.options.sampling_steps = 5000000;
  ASSERT_TRUE(runner->Submit(running, outcomes.Callback()).ok());
  ASSERT_TRUE(BecomesBusy(*runner)) << "no job started within 10 s";
  ASSERT_TRUE(runner->Submit(Spec("queued", 1), outcomes.Callback()).ok());
  auto progress_of = [&](const std::string& id) -> std::optional<int64_t> {
    for (const JobRunner::Progress& p : runner->JobsProgress()) {
      if (p.job_id == id) return p.progress;
    }
    return std::nullopt;
  };
  EXPECT_EQ(progress_of("queued"), 0);
  // The running job's count passes 1 (loaded) and keeps growing with its Heun steps (bounded
  // wait: 20 s each).
  auto wait_above = [&](int64_t value) {
    std::optional<int64_t> p = progress_of("running");
    for (int i = 0; i < 2000 && p.has_value() && *p <= value; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      p = progress_of("running");
    }
    return p;
  };
  const std::optional<int64_t> stepping = wait_above(1);
  ASSERT_TRUE(stepping.has_value());
  ASSERT_GT(*stepping, 1);
  const std::optional<int64_t> later = wait_above(*stepping);
  ASSERT_TRUE(later.has_value());
  EXPECT_GT(*later, *stepping);
  runner->CancelAll();
  ASSERT_TRUE(runner->WaitIdle(absl::Seconds(30)));
  EXPECT_TRUE(runner->JobsProgress().empty());  // completed jobs are not listed
}

TEST_F(JobRunnerTest, DuplicateJobIdIsRefusedWhileTheFirstRuns) {
  auto runner = MakeRunner(1);
  Outcomes outcomes;
  JobSpec spec = Spec("dup", 0);
  spec.options.sampling_steps = 5000000;
  ASSERT_TRUE(runner->Submit(spec, outcomes.Callback()).ok());
  ASSERT_TRUE(BecomesBusy(*runner)) << "no job started within 10 s";
  EXPECT_EQ(runner->Submit(spec, outcomes.Callback()).code(), absl::StatusCode::kAlreadyExists);
  runner->Shutdown();
  EXPECT_EQ(outcomes.Wait("dup", absl::Seconds(1))->batch.status().code(),
            absl::StatusCode::kCancelled);
  EXPECT_EQ(runner->Submit(Spec("late", 1), outcomes.Callback()).code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(JobRunnerTest, SourceFailureIsTheJobsStatus) {
  auto runner =
      MakeRunner(1, [](const JobSpec&) -> absl::StatusOr<std::shared_ptr<const Synthesizer>> {
        return absl::FailedPreconditionError("checkpoint tiny@1: weights.pt has sha256 x");
      });
  Outcomes outcomes;
  ASSERT_TRUE(runner->Submit(Spec("bad", 0), outcomes.Callback()).ok());
  std::optional<JobOutcome> outcome = outcomes.Wait("bad", absl::Seconds(30));
  ASSERT_TRUE(outcome.has_value());
  EXPECT_EQ(outcome->batch.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(outcome->batch.status().message(), "checkpoint tiny@1: weights.pt has sha256 x");
}

TEST_F(JobRunnerTest, MetricsCountJobsStepsAndBusySlots) {
  auto runner = MakeRunner(2);
  Outcomes outcomes;
  ASSERT_TRUE(runner->Submit(Spec("a", 0), outcomes.Callback()).ok());
  ASSERT_TRUE(runner->Submit(Spec("b", 1), outcomes.Callback()).ok());
  ASSERT_TRUE(outcomes.Wait("a", absl::Seconds(60)).has_value());
  ASSERT_TRUE(outcomes.Wait("b", absl::Seconds(60)).has_value());
  ASSERT_TRUE(runner->WaitIdle(absl::Seconds(5)));
  const std::string text = metrics_->TextSnapshot();
  EXPECT_NE(text.find("rtdiff_worker_jobs_total{status=\"OK\"} 2"), std::string::npos) << text;
  EXPECT_NE(text.find("rtdiff_worker_sampler_steps_total 12"), std::string::npos) << text;
  EXPECT_NE(text.find("rtdiff_worker_job_duration_seconds_count 2"), std::string::npos) << text;
  EXPECT_NE(text.find("rtdiff_worker_busy_slots 0"), std::string::npos) << text;
}

}  // namespace
}  // namespace rtdiff
