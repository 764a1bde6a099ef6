#include "worker/coordinator_session.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "common/checkpoint/checkpoint.h"
#include "common/rpc/wire_format.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/scratch_dir.h"
#include "tests/worker/fake_coordinator.h"
#include "worker/checkpoint_cache.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using testing::FakeCoordinator;
using testing::FakeServer;

// The worker's messages of one kind for one job.
std::vector<v1::WorkerMessage> ForJob(const std::vector<v1::WorkerMessage>& all,
                                      const std::string& job_id) {
  std::vector<v1::WorkerMessage> out;
  for (const v1::WorkerMessage& m : all) {
    if ((m.has_result() && m.result().job_id() == job_id) ||
        (m.has_failure() && m.failure().job_id() == job_id)) {
      out.push_back(m);
    }
  }
  return out;
}

bool JobEnded(const std::vector<v1::WorkerMessage>& all, const std::string& job_id) {
  for (const v1::WorkerMessage& m : ForJob(all, job_id)) {
    if (m.has_failure() || m.result().last()) return true;
  }
  return false;
}

int Count(const std::vector<v1::WorkerMessage>& all, v1::WorkerMessage::KindCase kind) {
  return static_cast<int>(
      std::count_if(all.begin(), all.end(), [&](const auto& m) { return m.kind_case() == kind; }));
}

class CoordinatorSessionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_.path();
    checkpoint_dir_ = (root_ / "served").string();
    auto digest = testing::MakeTinyCheckpoint(checkpoint_dir_);
    ASSERT_TRUE(digest.ok()) << digest.status();
    digest_ = *digest;
    coordinator_.AddCheckpoint(digest_, checkpoint_dir_);
    server_ = std::make_unique<FakeServer>(&coordinator_);
    ASSERT_GT(server_->port(), 0);
    StartWorker();
  }

  void TearDown() override {
    StopWorker();
    server_.reset();
  }

  void StartWorker() {
    channel_ = MakeCoordinatorChannel(server_->address());
    CheckpointCache::Options cache_options;
    cache_options.cache_dir = (root_ / "cache").string();
    auto cache = CheckpointCache::Create(cache_options, channel_);
    ASSERT_TRUE(cache.ok()) << cache.status();
    cache_ = std::move(cache).value();
    JobRunner::Options runner_options;
    runner_options.slots = 2;
    CheckpointCache* checkpoints = cache_.get();
    auto runner = JobRunner::Create(runner_options, [checkpoints](const JobSpec& spec) {
      return checkpoints->GetSynthesizer(spec.model, spec.checkpoint_digest, spec.options);
    });
    ASSERT_TRUE(runner.ok());
    CoordinatorSession::Options options;
    options.coordinator = server_->address();
    options.worker_id = "test-worker";
    options.threads = 3;
    options.version = "test";
    options.initial_backoff_ms = 20;
    options.max_backoff_ms = 200;
    options.on_registration_change = [this](bool registered) {
      (registered ? registered_events_ : unregistered_events_).fetch_add(1);
    };
    auto session = CoordinatorSession::Create(options, channel_, std::move(runner).value());
    ASSERT_TRUE(session.ok()) << session.status();
    session_ = std::move(session).value();
    run_thread_ = std::thread([this] { session_->Run(); });
  }

  void StopWorker() {
    if (session_ == nullptr) return;
    session_->Stop();
    run_thread_.join();
    session_.reset();
  }

  v1::CoordinatorMessage Assignment(const std::string& job_id, int64_t job_index,
                                    int64_t sampling_steps = 5, int64_t states_per_job = 3) const {
    v1::CoordinatorMessage message;
    v1::JobAssignment* job = message.mutable_job();
    job->set_job_id(job_id);
    job->set_request_id("req-1");
    job->set_job_index(job_index);
    job->set_request_seed(99);
    job->set_model("tiny@1");
    job->set_checkpoint_digest(digest_);
    job->mutable_options()->set_ood_truncation(false);
    job->mutable_options()->set_states_per_job(states_per_job);
    job->mutable_options()->set_noises_per_state(2);
    job->mutable_options()->set_sampling_steps(sampling_steps);
    return message;
  }

  // A job that runs for many seconds within the job limits (kMaxSamplingSteps steps of 2048
  // windows), to be cancelled or lost while it runs.
  v1::CoordinatorMessage LongAssignment(const std::string& job_id) const {
    return Assignment(job_id, 0, kMaxSamplingSteps, /*states_per_job=*/1024);
  }

  bool WaitRegistered(int n) {
    for (int i = 0; i < 1000 && registered_events_.load() < n; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return registered_events_.load() >= n;
  }

  testing::ScratchDir scratch_{"coordinator_session_test"};  // first: outlives what uses its files
  fs::path root_;
  std::string checkpoint_dir_, digest_;
  FakeCoordinator coordinator_;
  std::unique_ptr<FakeServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<CheckpointCache> cache_;
  std::unique_ptr<CoordinatorSession> session_;
  std::thread run_thread_;
  std::atomic<int> registered_events_{0}, unregistered_events_{0};
};

TEST_F(CoordinatorSessionTest, RegistersFirstThenHeartbeatsAtTheCoordinatorsInterval) {
  ASSERT_TRUE(WaitRegistered(1));
  ASSERT_TRUE(coordinator_.WaitFor(
      [](const auto& all) { return Count(all, v1::WorkerMessage::kHeartbeat) >= 3; },
      absl::Seconds(10)));
  const std::vector<v1::WorkerMessage> all = coordinator_.Received();
  ASSERT_TRUE(all.front().has_register_());
  const v1::RegisterWorker& reg = all.front().register_();
  EXPECT_EQ(reg.worker_id(), "test-worker");
  EXPECT_EQ(reg.slots(), 2);
  EXPECT_EQ(reg.threads(), 3);
  EXPECT_EQ(reg.version(), "test");
  EXPECT_EQ(reg.protocol_version(), 1);
  int64_t last_sequence = 0;
  for (const auto& m : all) {
    if (!m.has_heartbeat()) continue;
    EXPECT_GT(m.heartbeat().sequence(), last_sequence);
    last_sequence = m.heartbeat().sequence();
    EXPECT_EQ(m.heartbeat().busy_slots(), 0);
  }
}

TEST_F(CoordinatorSessionTest, AssignedJobStreamsChunksEqualToRunJob) {
  ASSERT_TRUE(WaitRegistered(1));
  coordinator_.Send(Assignment("req-1/4/0", 4));
  ASSERT_TRUE(coordinator_.WaitFor([](const auto& all) { return JobEnded(all, "req-1/4/0"); },
                                   absl::Seconds(60)));
  const std::vector<v1::WorkerMessage> chunks = ForJob(coordinator_.Received(), "req-1/4/0");
  TransitionBatch received;
  for (size_t i = 0; i < chunks.size(); ++i) {
    ASSERT_TRUE(chunks[i].has_result()) << chunks[i].DebugString();
    EXPECT_EQ(chunks[i].result().last(), i + 1 == chunks.size());
    ASSERT_TRUE(AppendWireBatch(chunks[i].result().batch(), 0, &received).ok());
  }
  EXPECT_EQ(chunks.back().result().sampler_steps(), 5);
  EXPECT_GT(chunks.back().result().seconds(), 0);

  SynthesisOptions options;
  options.ood_truncation = false;
  options.states_per_job = 3;
  options.noises_per_state = 2;
  options.sampling_steps = 5;
  auto checkpoint = LoadCheckpoint(checkpoint_dir_);
  ASSERT_TRUE(checkpoint.ok());
  auto synth = MakeSynthesizer(std::move(checkpoint).value(), options);
  ASSERT_TRUE(synth.ok());
  auto expected = (*synth)->RunJob(99, 4, nullptr);
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(received.observations.data, expected->observations.data);
  EXPECT_EQ(received.actions.data, expected->actions.data);
  EXPECT_EQ(received.next_observations.data, expected->next_observations.data);
  EXPECT_EQ(received.rewards, expected->rewards);
  EXPECT_EQ(received.timeouts, expected->timeouts);
  EXPECT_EQ(received.trajectories.size(), expected->trajectories.size());
}

TEST_F(CoordinatorSessionTest, CancelJobIsAnsweredWithANonRetryableCancelledFailure) {
  ASSERT_TRUE(WaitRegistered(1));
  coordinator_.Send(LongAssignment("req-1/0/0"));
  ASSERT_TRUE(coordinator_.WaitFor(
      [](const auto& all) {
        for (const auto& m : all) {
          if (m.has_heartbeat() && m.heartbeat().busy_slots() == 1) return true;
        }
        return false;
      },
      absl::Seconds(30)));
  v1::CoordinatorMessage cancel;
  cancel.mutable_cancel()->set_job_id("req-1/0/0");
  coordinator_.Send(cancel);
  ASSERT_TRUE(coordinator_.WaitFor([](const auto& all) { return JobEnded(all, "req-1/0/0"); },
                                   absl::Seconds(10)));
  const auto messages = ForJob(coordinator_.Received(), "req-1/0/0");
  ASSERT_EQ(messages.size(), 1u);
  ASSERT_TRUE(messages[0].has_failure());
  EXPECT_EQ(messages[0].failure().code(), static_cast<int>(absl::StatusCode::kCancelled));
  EXPECT_FALSE(messages[0].failure().retryable());
}

TEST_F(CoordinatorSessionTest, CorruptCheckpointIsANonRetryableFailedPreconditionNamingTheFile) {
  ASSERT_TRUE(WaitRegistered(1));
  coordinator_.SetCorruption(kWeightsFile, FakeCoordinator::Corruption::kFlipByteAnnounceOriginal);
  coordinator_.Send(Assignment("req-1/0/0", 0));
  ASSERT_TRUE(coordinator_.WaitFor([](const auto& all) { return JobEnded(all, "req-1/0/0"); },
                                   absl::Seconds(30)));
  const auto messages = ForJob(coordinator_.Received(), "req-1/0/0");
  ASSERT_EQ(messages.size(), 1u);
  ASSERT_TRUE(messages[0].has_failure());
  EXPECT_EQ(messages[0].failure().code(), static_cast<int>(absl::StatusCode::kFailedPrecondition));
  EXPECT_FALSE(messages[0].failure().retryable());
  EXPECT_NE(messages[0].failure().message().find(kWeightsFile), std::string::npos);
  EXPECT_NE(messages[0].failure().message().find(digest_), std::string::npos);
}

TEST_F(CoordinatorSessionTest, MalformedAssignmentIsANonRetryableInvalidArgument) {
  ASSERT_TRUE(WaitRegistered(1));
  v1::CoordinatorMessage message = Assignment("req-1/0/0", 0);
  message.mutable_job()->mutable_initial_states()->set_rows(2);
  message.mutable_job()->mutable_initial_states()->set_obs_dim(4);
  message.mutable_job()->mutable_initial_states()->add_values(1.0f);  // 1 value, not 8
  coordinator_.Send(message);
  ASSERT_TRUE(coordinator_.WaitFor([](const auto& all) { return JobEnded(all, "req-1/0/0"); },
                                   absl::Seconds(10)));
  const auto messages = ForJob(coordinator_.Received(), "req-1/0/0");
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_EQ(messages[0].failure().code(), static_cast<int>(absl::StatusCode::kInvalidArgument));
  EXPECT_FALSE(messages[0].failure().retryable());
  EXPECT_NE(messages[0].failure().message().find("initial_states"), std::string::npos);
}

TEST_F(CoordinatorSessionTest, ReconnectsAndRegistersAgainAfterTheCoordinatorRestarts) {
  ASSERT_TRUE(WaitRegistered(1));
  const int port = server_->port();
  server_.reset();
  for (int i = 0; i < 500 && unregistered_events_.load() < 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(unregistered_events_.load(), 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // a few failed attempts
  server_ = std::make_unique<FakeServer>(&coordinator_, port);
  ASSERT_EQ(server_->port(), port);
  ASSERT_TRUE(WaitRegistered(2));
  EXPECT_EQ(session_->registrations(), 2);
  // The new session works: a job assigned on it completes.
  coordinator_.Send(Assignment("req-2/0/0", 0));
  EXPECT_TRUE(coordinator_.WaitFor([](const auto& all) { return JobEnded(all, "req-2/0/0"); },
                                   absl::Seconds(60)));
}

TEST_F(CoordinatorSessionTest, LostSessionCancelsItsRunningJobs) {
  ASSERT_TRUE(WaitRegistered(1));
  coordinator_.Send(LongAssignment("req-1/0/0"));
  ASSERT_TRUE(coordinator_.WaitFor(
      [](const auto& all) {
        for (const auto& m : all) {
          if (m.has_heartbeat() && m.heartbeat().busy_slots() == 1) return true;
        }
        return false;
      },
      absl::Seconds(30)));
  coordinator_.DropSessions();
  ASSERT_TRUE(WaitRegistered(2));
  EXPECT_TRUE(session_->runner().WaitIdle(absl::Seconds(10)));
  EXPECT_EQ(session_->runner().busy_slots(), 0);
  // Its outcome belonged to the lost session and is not sent on the new one.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_TRUE(ForJob(coordinator_.Received(), "req-1/0/0").empty());
}

}  // namespace
}  // namespace rtdiff
