#include "common/rpc/job_assignment.h"

#include <gtest/gtest.h>

#include <limits>

#include "common/synthesis/job_contract.h"

namespace rtdiff {
namespace {

v1::InitialStates States(int64_t rows, int64_t obs_dim) {
  v1::InitialStates s;
  s.set_rows(rows);
  s.set_obs_dim(obs_dim);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t c = 0; c < obs_dim; ++c) s.add_values(static_cast<float>(10 * r + c));
    s.add_terminal(r % 3 == 0);
  }
  return s;
}

TEST(JobAssignmentTest, EncodedByTheCoordinatorDecodedByTheWorkerWithTheJobsOwnStates) {
  v1::SynthesisOptions options;
  options.set_states_per_job(3);
  options.set_noises_per_state(2);
  const v1::InitialStates all = States(10, 2);
  JobAssignmentSource source;
  source.job_id = "r1/4/1";
  source.request_id = "r1";
  source.model = "maze@1";
  source.checkpoint_digest = std::string(64, 'a');
  source.job_index = 4;
  source.request_seed = 99;
  source.options = &options;
  source.initial_states = &all;
  const absl::StatusOr<v1::JobAssignment> encoded = EncodeJobAssignment(source);
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  const v1::JobAssignment& wire = *encoded;
  EXPECT_EQ(wire.initial_states().rows(), 3);  // only this job's K rows travel

  absl::StatusOr<JobSpec> spec = DecodeJobAssignment(wire);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->job_id, "r1/4/1");
  EXPECT_EQ(spec->job_index, 4);
  EXPECT_EQ(spec->request_seed, 99u);
  EXPECT_EQ(spec->model, "maze@1");
  EXPECT_EQ(spec->options.states_per_job, 3);
  ASSERT_EQ(spec->initial_states.rows, 3);
  for (int64_t i = 0; i < 3; ++i) {
    const int64_t row = (4 * 3 + i) % 10;  // rows 2, 3, 4 of the request's
    EXPECT_EQ(spec->initial_states.row(i)[0], static_cast<float>(10 * row));
    EXPECT_EQ(spec->initial_states.row(i)[1], static_cast<float>(10 * row + 1));
    EXPECT_EQ(spec->initial_terminal[static_cast<size_t>(i)], row % 3 == 0 ? 1 : 0);
  }

  source.initial_states = nullptr;  // from the checkpoint's pool
  EXPECT_EQ(DecodeJobAssignment(*EncodeJobAssignment(source))->initial_states.rows, 0);
}

// The coordinator's last check before it selects rows: a job index outside [0, kMaxJobIndex)
// (one that wrapped to -2^63) or states that do not fill rows × obs_dim select nothing.
TEST(JobAssignmentTest, EncodingRefusesIndicesAndArraysThatWouldSelectOutsideTheStates) {
  v1::SynthesisOptions options;
  options.set_states_per_job(4);
  options.set_noises_per_state(1);
  v1::InitialStates all = States(5, 2);
  JobAssignmentSource source;
  source.job_id = "r1/0/1";
  source.options = &options;
  source.initial_states = &all;
  for (const int64_t job : {std::numeric_limits<int64_t>::min(), int64_t{-1}, kMaxJobIndex,
                            std::numeric_limits<int64_t>::max()}) {
    source.job_index = job;
    const absl::StatusOr<v1::JobAssignment> a = EncodeJobAssignment(source);
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument) << job;
    EXPECT_NE(a.status().message().find("job_index"), std::string::npos) << a.status();
  }
  source.job_index = kMaxJobIndex - 1;
  ASSERT_TRUE(EncodeJobAssignment(source).ok());
  all.set_rows(6);  // 10 values for 6 · 2
  source.job_index = 1;
  EXPECT_NE(EncodeJobAssignment(source).status().message().find("do not fill rows 6"),
            std::string::npos);
  all.set_rows(int64_t{1} << 62);  // · 2 does not wrap to a match either
  EXPECT_FALSE(EncodeJobAssignment(source).ok());
}

TEST(JobAssignmentTest, MalformedAssignmentsAreRefusedNamingTheField) {
  v1::JobAssignment a;
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("job_id"), std::string::npos);
  a.set_job_id("j");
  a.set_job_index(-1);
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("job_index"), std::string::npos);
  a.set_job_index(kMaxJobIndex);
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("job_index"), std::string::npos);
  a.set_job_index(0);
  a.mutable_options()->set_states_per_job(int64_t{1} << 40);  // a job no worker could hold
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("JobAssignment.options"),
            std::string::npos);
  a.mutable_options()->clear_states_per_job();
  a.mutable_initial_states()->set_rows(int64_t{1} << 62);  // rows · obs_dim 4 wraps to 0 values
  a.mutable_initial_states()->set_obs_dim(4);
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("initial_states.values"),
            std::string::npos);
  a.mutable_initial_states()->set_rows(2);
  a.mutable_initial_states()->set_obs_dim(2);
  a.mutable_initial_states()->add_values(1);
  EXPECT_NE(DecodeJobAssignment(a).status().message().find("initial_states.values"),
            std::string::npos);
}

}  // namespace
}  // namespace rtdiff
