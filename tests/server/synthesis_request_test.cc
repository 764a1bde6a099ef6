#include "server/synthesis_request.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "common/synthesis/job_contract.h"

namespace rtdiff::server {
namespace {

class SynthesisRequestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_.info.set_name("maze");
    model_.info.set_version("3");
    model_.info.set_direction("reverse");
    model_.info.set_horizon(5);
    model_.info.set_obs_dim(2);
    model_.info.set_action_dim(1);
    model_.info.set_has_ood_detector(true);
    model_.info.set_digest("abc");
    request_.set_model("maze");
    request_.set_num_transitions(100);
    request_.set_seed(9);
  }

  absl::Status Check() { return MakeRequestSpec(request_, model_).status(); }

  void ExpectInvalid(const std::string& field) {
    const absl::Status status = Check();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
    EXPECT_NE(status.message().find(field), std::string::npos) << status;
  }

  ModelEntry model_;
  v1::SynthesizeRequest request_;
};

TEST_F(SynthesisRequestTest, ResolvesDefaultsAndTheModel) {
  auto spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->model, "maze@3");
  EXPECT_EQ(spec->checkpoint_digest, "abc");
  EXPECT_EQ(spec->num_transitions, 100);
  EXPECT_EQ(spec->seed, 9u);
  EXPECT_EQ(spec->max_trajectory_length, 5);
  EXPECT_EQ(spec->options.states_per_job(), 32);
  EXPECT_EQ(spec->options.noises_per_state(), 8);
  EXPECT_TRUE(spec->options.has_ood_truncation() && spec->options.ood_truncation());
  EXPECT_EQ(spec->max_transitions_per_job(), 32 * 8 * 5);
  EXPECT_FALSE(spec->initial_states.has_value());
}

TEST_F(SynthesisRequestTest, AResumePointIsCheckedAndCarriedIntoTheSpec) {
  request_.set_model("maze@3");
  request_.mutable_resume()->set_job(2);
  request_.mutable_resume()->set_stream_offset(40);
  auto spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->first_job, 2);
  EXPECT_EQ(spec->first_stream_offset, 40);

  request_.set_model("maze");  // a bare name could resolve to a newer version
  ExpectInvalid("resume: model must be name@version");
  request_.set_model("maze@3");
  request_.mutable_resume()->set_stream_offset(100);  // = N: nothing left to send
  ExpectInvalid("stream_offset in [0, num_transitions = 100)");
  request_.mutable_resume()->set_job(-1);
  request_.mutable_resume()->set_stream_offset(0);
  ExpectInvalid("resume: job must be in [0, ");
  request_.mutable_resume()->set_job(0);
  request_.mutable_resume()->set_stream_offset(1);  // job 0 starts the stream
  ExpectInvalid("cannot precede job 0");
  request_.set_num_transitions(100000);
  request_.mutable_resume()->set_job(1);
  request_.mutable_resume()->set_stream_offset(32 * 8 * 5 * 2);  // one job cannot yield that
  ExpectInvalid("cannot precede job 1");
}

TEST_F(SynthesisRequestTest, TransitionModelsYieldOneTransitionPerTrajectory) {
  model_.info.set_direction("transition");
  model_.info.set_horizon(0);
  auto spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->max_trajectory_length, 1);
}

TEST_F(SynthesisRequestTest, RejectsBadFieldsNamingThem) {
  request_.set_num_transitions(0);
  ExpectInvalid("num_transitions");
  request_.set_num_transitions(10);
  request_.mutable_options()->set_dis_m(-1);
  ExpectInvalid("dis_m");
  request_.mutable_options()->clear_dis_m();
  request_.mutable_options()->set_states_per_job(0);
  ExpectInvalid("states_per_job");
  request_.mutable_options()->set_states_per_job(1000);
  request_.mutable_options()->set_noises_per_state(1000);
  ExpectInvalid("states_per_job · noises_per_state");
  request_.mutable_options()->clear_states_per_job();
  request_.mutable_options()->clear_noises_per_state();
  request_.mutable_options()->set_sampling_steps(kMaxSamplingSteps + 1);
  ExpectInvalid("sampling_steps");
}

TEST_F(SynthesisRequestTest, OodTruncationNeedsADetector) {
  model_.info.set_has_ood_detector(false);
  EXPECT_EQ(Check().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(Check().message().find("maze@3"), std::string::npos);
  request_.mutable_options()->set_ood_truncation(false);
  EXPECT_TRUE(Check().ok());
}

TEST_F(SynthesisRequestTest, EnvRewardsNeedARegisteredEnvironmentAndTravelInTheSpec) {
  request_.mutable_options()->set_rewards(v1::REWARD_SOURCE_ENV);
  EXPECT_EQ(Check().code(), absl::StatusCode::kFailedPrecondition);  // env_name is empty
  EXPECT_NE(Check().message().find("options.rewards"), std::string::npos) << Check();
  EXPECT_NE(Check().message().find("maze@3"), std::string::npos) << Check();
  model_.info.set_env_name("maze2d-umaze");
  auto spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->options.rewards(), v1::REWARD_SOURCE_ENV);
  request_.mutable_options()->clear_rewards();
  spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok());
  EXPECT_EQ(spec->options.rewards(), v1::REWARD_SOURCE_MODEL);
}

TEST_F(SynthesisRequestTest, ChecksInitialStatesAgainstTheModel) {
  v1::InitialStates* s = request_.mutable_initial_states();
  s->set_rows(2);
  s->set_obs_dim(3);
  ExpectInvalid("initial_states.obs_dim");
  s->set_obs_dim(2);
  for (float v : {1.0f, 2.0f, 3.0f}) s->add_values(v);
  ExpectInvalid("initial_states.values");
  s->add_values(std::nanf(""));
  ExpectInvalid("initial_states.values[3]");
  s->set_values(3, 4.0f);
  s->add_terminal(true);
  ExpectInvalid("initial_states.terminal");
  s->add_terminal(false);
  auto spec = MakeRequestSpec(request_, model_);
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_TRUE(spec->initial_states.has_value());
  EXPECT_EQ(spec->initial_states->values_size(), 4);
  s->set_rows(0);
  ExpectInvalid("initial_states.rows");
}

// Products of client-supplied int64s must not wrap into values that pass: each crafted
// request below would pass a check that multiplies.
TEST_F(SynthesisRequestTest, CraftedSizesThatWouldOverflowAreRefused) {
  model_.info.set_obs_dim(4);
  v1::InitialStates* s = request_.mutable_initial_states();
  s->set_obs_dim(4);
  // rows · 4 = 2^64 wraps to 0: with no values a multiplying check would pass.
  s->set_rows(int64_t{1} << 62);
  ExpectInvalid("initial_states.values");
  // rows · 4 = 2^64 + 4 wraps to 4, the number of values sent.
  s->set_rows((int64_t{1} << 62) + 1);
  for (float v : {1.0f, 2.0f, 3.0f, 4.0f}) s->add_values(v);
  ExpectInvalid("initial_states.values");
  request_.clear_initial_states();

  // 2^32 · 2^32 wraps to 0, which is <= the window limit.
  request_.mutable_options()->set_states_per_job(int64_t{1} << 32);
  request_.mutable_options()->set_noises_per_state(int64_t{1} << 32);
  ExpectInvalid("states_per_job · noises_per_state");
  request_.mutable_options()->clear_states_per_job();
  request_.mutable_options()->clear_noises_per_state();

  request_.set_num_transitions(std::numeric_limits<int64_t>::max());
  ExpectInvalid("num_transitions");
  request_.set_num_transitions(kMaxTransitions);
  EXPECT_TRUE(Check().ok()) << Check();
}

// Every integer of the request at its extremes: each is refused naming its field (or, for the
// ones with no bound, admitted), and nothing it is used in wraps. A resume at job 2^63 − 3 with
// explicit states once made the scheduler's job counter wrap to −2^63 and copy "states" from
// before the values array.
TEST_F(SynthesisRequestTest, EveryWireIntegerAtItsExtremesIsRefusedNamingItsField) {
  constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  struct Case {
    const char* what;
    std::function<void(v1::SynthesizeRequest&)> set;
    const char* field;  // expected in the message; nullptr = admitted
  };
  const std::vector<Case> cases = {
      {"num_transitions min", [](auto& r) { r.set_num_transitions(kMin); }, "num_transitions"},
      {"num_transitions -1", [](auto& r) { r.set_num_transitions(-1); }, "num_transitions"},
      {"num_transitions max", [](auto& r) { r.set_num_transitions(kMax); }, "num_transitions"},
      {"seed max", [](auto& r) { r.set_seed(std::numeric_limits<uint64_t>::max()); }, nullptr},
      {"steps min", [](auto& r) { r.mutable_options()->set_sampling_steps(kMin); },
       "sampling_steps"},
      {"steps max", [](auto& r) { r.mutable_options()->set_sampling_steps(kMax); },
       "sampling_steps"},
      {"noises min", [](auto& r) { r.mutable_options()->set_noises_per_state(kMin); },
       "noises_per_state"},
      {"noises max", [](auto& r) { r.mutable_options()->set_noises_per_state(kMax); },
       "states_per_job · noises_per_state"},
      {"states_per_job min", [](auto& r) { r.mutable_options()->set_states_per_job(kMin); },
       "states_per_job"},
      {"states_per_job max", [](auto& r) { r.mutable_options()->set_states_per_job(kMax); },
       "states_per_job · noises_per_state"},
      {"dis_m nan", [](auto& r) { r.mutable_options()->set_dis_m(std::nan("")); }, "dis_m"},
      {"dis_m -inf",
       [](auto& r) { r.mutable_options()->set_dis_m(-std::numeric_limits<double>::infinity()); },
       "dis_m"},
      {"rows min", [](auto& r) { r.mutable_initial_states()->set_rows(kMin); },
       "initial_states.rows"},
      {"rows max", [](auto& r) { r.mutable_initial_states()->set_rows(kMax); },
       "initial_states.values"},
      {"obs_dim min", [](auto& r) { r.mutable_initial_states()->set_obs_dim(kMin); },
       "initial_states.obs_dim"},
      {"obs_dim max", [](auto& r) { r.mutable_initial_states()->set_obs_dim(kMax); },
       "initial_states.obs_dim"},
      {"resume job min", [](auto& r) { r.mutable_resume()->set_job(kMin); }, "resume: job"},
      {"resume job max", [](auto& r) { r.mutable_resume()->set_job(kMax); }, "resume: job"},
      {"resume job max - 2", [](auto& r) { r.mutable_resume()->set_job(kMax - 2); }, "resume: job"},
      {"resume job at the index limit", [](auto& r) { r.mutable_resume()->set_job(kMaxJobIndex); },
       "resume: job"},
      {"resume job below the index limit",
       [](auto& r) { r.mutable_resume()->set_job(kMaxJobIndex - 1); }, nullptr},
      {"resume offset min", [](auto& r) { r.mutable_resume()->set_stream_offset(kMin); },
       "stream_offset"},
      {"resume offset max", [](auto& r) { r.mutable_resume()->set_stream_offset(kMax); },
       "stream_offset"},
  };
  for (const Case& c : cases) {
    // A valid request with explicit states and a resume point, then one field set to its extreme.
    v1::SynthesizeRequest r;
    r.set_model("maze@3");
    r.set_num_transitions(1000);
    v1::InitialStates* states = r.mutable_initial_states();
    states->set_rows(3);
    states->set_obs_dim(2);
    for (int i = 0; i < 6; ++i) states->add_values(static_cast<float>(i));
    r.mutable_resume()->set_job(5);
    r.mutable_resume()->set_stream_offset(0);
    c.set(r);
    const absl::StatusOr<RequestSpec> spec = MakeRequestSpec(r, model_);
    if (c.field == nullptr) {
      EXPECT_TRUE(spec.ok()) << c.what << ": " << spec.status();
      continue;
    }
    EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument) << c.what;
    EXPECT_NE(spec.status().message().find(c.field), std::string::npos)
        << c.what << ": " << spec.status();
  }
}

}  // namespace
}  // namespace rtdiff::server
