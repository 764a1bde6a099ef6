#include "common/rpc/job_messages.h"

#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

#include "common/rpc/job_assignment.h"
#include "common/rpc/wire_format.h"
#include "common/synthesis/job_contract.h"

namespace rtdiff {
namespace {

// A batch of `trajectories` trajectories of 4 transitions each, obs 3, action 2.
TransitionBatch MakeBatch(int64_t trajectories) {
  TransitionBatch batch;
  const int64_t rows = 4 * trajectories;
  batch.observations = FloatMatrix(rows, 3);
  batch.actions = FloatMatrix(rows, 2);
  batch.next_observations = FloatMatrix(rows, 3);
  for (int64_t r = 0; r < rows; ++r) {
    batch.observations.at(r, 0) = static_cast<float>(r);
    batch.next_observations.at(r, 0) = static_cast<float>(r + 1);
  }
  batch.rewards.assign(rows, 0.5f);
  batch.terminals.assign(rows, 0);
  batch.timeouts.assign(rows, 0);
  for (int64_t t = 0; t < trajectories; ++t) {
    batch.timeouts[4 * t + 3] = 1;
    batch.trajectories.push_back({7, 11, t, 0, 4, 4 * t, -1.0f});
  }
  return batch;
}

TEST(JobMessagesTest, LargeResultIsSplitIntoChunksWithLastOnTheFinalOne) {
  const int64_t max_rows = MaxRowsPerMessage(3, 2);
  JobOutcome outcome;
  outcome.batch = MakeBatch(max_rows / 2);  // 2 × max_rows rows → 2 chunks (or 3 at a boundary)
  outcome.sampler_steps = 128;
  outcome.seconds = 1.5;
  const std::vector<v1::WorkerMessage> messages = JobOutcomeMessages("r/7/0", outcome);
  ASSERT_GE(messages.size(), 2u);
  TransitionBatch reassembled;
  for (size_t i = 0; i < messages.size(); ++i) {
    ASSERT_TRUE(messages[i].has_result());
    const v1::JobResultChunk& chunk = messages[i].result();
    EXPECT_EQ(chunk.job_id(), "r/7/0");
    EXPECT_LE(chunk.ByteSizeLong(), 2u << 20);  // well under 4 MiB
    const bool last = i + 1 == messages.size();
    EXPECT_EQ(chunk.last(), last);
    EXPECT_EQ(chunk.sampler_steps(), last ? 128 : 0);
    ASSERT_TRUE(AppendWireBatch(chunk.batch(), 0, &reassembled).ok());
  }
  EXPECT_EQ(messages.back().result().seconds(), 1.5);
  EXPECT_EQ(reassembled.observations.data, outcome.batch->observations.data);
  EXPECT_EQ(reassembled.trajectories.size(), outcome.batch->trajectories.size());
}

// The coordinator's side of the same messages: the chunks reassemble into the job's batch when
// they fit the job's shape, and what the job cannot hold is refused, naming it.
TEST(JobMessagesTest, TheCoordinatorReassemblesChunksAndRefusesWhatTheJobCannotHold) {
  const int64_t trajectories = MaxRowsPerMessage(3, 2) / 2;  // two chunks or more
  TransitionBatch batch = MakeBatch(trajectories);
  for (TrajectoryRecord& t : batch.trajectories) t.job_seed = JobSeed(5, 7);
  JobOutcome outcome;
  outcome.batch = batch;
  const std::vector<v1::WorkerMessage> messages = JobOutcomeMessages("r/7/0", outcome);
  ASSERT_GE(messages.size(), 2u);
  const JobShape shape{trajectories, 1, 4};
  auto reassemble = [&](const JobShape& s, int64_t job_index) {
    TransitionBatch got;
    for (const v1::WorkerMessage& m : messages) {
      if (absl::Status st = AppendJobResultChunk(m.result(), s, 5, job_index, &got); !st.ok()) {
        return absl::StatusOr<TransitionBatch>(st);
      }
    }
    return absl::StatusOr<TransitionBatch>(got);
  };
  absl::StatusOr<TransitionBatch> got = reassemble(shape, 7);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->observations.data, batch.observations.data);
  EXPECT_EQ(got->trajectories.size(), batch.trajectories.size());

  EXPECT_NE(reassemble(JobShape{trajectories - 1, 1, 4}, 7).status().message().find("at most"),
            std::string::npos);
  EXPECT_NE(reassemble(shape, 8).status().message().find("expected job 8"), std::string::npos);
  v1::JobResultChunk poisoned = messages[0].result();
  poisoned.mutable_batch()->set_observations(0, std::numeric_limits<float>::quiet_NaN());
  TransitionBatch part;
  EXPECT_EQ(AppendJobResultChunk(poisoned, shape, 5, 7, &part).message(),
            "observations of transition 0 is not finite");
}

TEST(JobMessagesTest, EmptyResultIsOneLastChunk) {
  JobOutcome outcome;
  outcome.batch = MakeBatch(0);
  const auto messages = JobOutcomeMessages("r/0/0", outcome);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_TRUE(messages[0].result().last());
  EXPECT_EQ(messages[0].result().batch().rows(), 0);
}

TEST(JobMessagesTest, FailureCarriesCodeMessageAndRetryability) {
  struct Case {
    absl::Status status;
    bool retryable;
  };
  for (const Case& c :
       std::vector<Case>{{absl::FailedPreconditionError("weights.pt sha256 mismatch"), false},
                         {absl::InvalidArgumentError("states_per_job must be >= 1"), false},
                         {absl::CancelledError("cancelled"), false},
                         {absl::NotFoundError("unknown digest"), false},
                         {absl::UnavailableError("coordinator gone"), true},
                         {absl::InternalError("LibTorch failed"), true},
                         {absl::ResourceExhaustedError("queue full"), true},
                         {absl::DeadlineExceededError("fetch too slow"), true}}) {
    JobOutcome outcome;
    outcome.batch = c.status;
    const auto messages = JobOutcomeMessages("r/1/2", outcome);
    ASSERT_EQ(messages.size(), 1u);
    ASSERT_TRUE(messages[0].has_failure());
    const v1::JobFailure& failure = messages[0].failure();
    EXPECT_EQ(failure.job_id(), "r/1/2");
    EXPECT_EQ(failure.code(), static_cast<int>(c.status.code()));
    EXPECT_EQ(failure.message(), c.status.message());
    EXPECT_EQ(failure.retryable(), c.retryable) << c.status;
  }
}

TEST(JobMessagesTest, AssignmentBecomesASpecWithDefaultsForUnsetOptions) {
  v1::JobAssignment a;
  a.set_job_id("req/3/1");
  a.set_request_id("req");
  a.set_job_index(3);
  a.set_request_seed(0xFFFFFFFFFFFFFFF0ull);
  a.set_model("maze@2");
  a.set_checkpoint_digest(std::string(64, 'b'));
  a.mutable_options()->set_sampling_steps(16);
  v1::InitialStates* states = a.mutable_initial_states();
  states->set_rows(2);
  states->set_obs_dim(3);
  for (int i = 0; i < 6; ++i) states->add_values(static_cast<float>(i));
  states->add_terminal(false);
  states->add_terminal(true);

  absl::StatusOr<JobSpec> spec = DecodeJobAssignment(a);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->job_id, "req/3/1");
  EXPECT_EQ(spec->job_index, 3);
  EXPECT_EQ(spec->request_seed, 0xFFFFFFFFFFFFFFF0ull);
  EXPECT_EQ(spec->model, "maze@2");
  EXPECT_EQ(spec->options.sampling_steps, 16);
  EXPECT_EQ(spec->options.states_per_job, SynthesisOptions().states_per_job);
  EXPECT_EQ(spec->options.ood_truncation, SynthesisOptions().ood_truncation);
  EXPECT_EQ(spec->initial_states.rows, 2);
  EXPECT_EQ(spec->initial_states.at(1, 2), 5.0f);
  EXPECT_EQ(spec->initial_terminal, (std::vector<uint8_t>{0, 1}));

  a.mutable_initial_states()->add_terminal(true);  // 3 flags for 2 rows
  EXPECT_EQ(DecodeJobAssignment(a).status().code(), absl::StatusCode::kInvalidArgument);
  a.clear_initial_states();
  a.set_job_id("");
  EXPECT_EQ(DecodeJobAssignment(a).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rtdiff
