#include "server/synthesis_request.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/env/env_reward.h"
#include "common/rpc/wire_format.h"
#include "common/synthesis/job_contract.h"
#include "common/synthesis/synthesis_options.h"

namespace rtdiff::server {
namespace {

absl::Status CheckInitialStates(const v1::InitialStates& s, int64_t obs_dim) {
  if (s.rows() <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("initial_states.rows must be > 0, got ", s.rows()));
  }
  if (s.obs_dim() != obs_dim) {
    return absl::InvalidArgumentError(absl::StrCat("initial_states.obs_dim is ", s.obs_dim(),
                                                   ", the model's obs_dim is ", obs_dim));
  }
  // rows · obs_dim compared without forming a product that could wrap: obs_dim >= 1 here (the
  // model's), and values_size() fits an int.
  if (s.rows() > s.values_size() / obs_dim || s.values_size() != s.rows() * obs_dim) {
    return absl::InvalidArgumentError(absl::StrCat("initial_states.values has ", s.values_size(),
                                                   " values, expected rows · obs_dim = ", s.rows(),
                                                   " · ", obs_dim));
  }
  for (int i = 0; i < s.values_size(); ++i) {
    if (!std::isfinite(s.values(i))) {
      return absl::InvalidArgumentError(
          absl::StrCat("initial_states.values[", i, "] (row ", i / obs_dim, ") is not finite"));
    }
  }
  if (s.terminal_size() != 0 && s.terminal_size() != s.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("initial_states.terminal has ",
                                                   s.terminal_size(),
                                                   " flags, expected 0 or rows = ", s.rows()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RequestSpec> MakeRequestSpec(const v1::SynthesizeRequest& request,
                                            const ModelEntry& model) {
  if (request.num_transitions() <= 0 || request.num_transitions() > kMaxTransitions) {
    return absl::InvalidArgumentError(absl::StrCat(
        "num_transitions must be in [1, ", kMaxTransitions, "], got ", request.num_transitions()));
  }
  const SynthesisOptions options = FromWireOptions(request.options());
  if (absl::Status status = ValidateJobLimits(options); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("options: ", status.message()));
  }
  const v1::ModelInfo& info = model.info;
  if (options.ood_truncation && !info.has_ood_detector()) {
    return OodDetectorMissingError(absl::StrCat("model ", model.qualified_name()));
  }
  if (options.rewards == RewardSource::kEnv) {
    if (absl::StatusOr<EnvReward> reward = EnvReward::ForEnv(info.env_name()); !reward.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("options.rewards = REWARD_SOURCE_ENV: model ", model.qualified_name(), ": ",
                       reward.status().message()));
    }
  }
  RequestSpec spec;
  if (request.has_initial_states()) {
    if (absl::Status status = CheckInitialStates(request.initial_states(), info.obs_dim());
        !status.ok()) {
      return status;
    }
    spec.initial_states = request.initial_states();
  }
  spec.model = model.qualified_name();
  spec.checkpoint_digest = info.digest();
  spec.obs_dim = info.obs_dim();
  spec.action_dim = info.action_dim();
  spec.max_trajectory_length = info.direction() == "transition" ? 1 : info.horizon();
  spec.num_transitions = request.num_transitions();
  spec.seed = request.seed();
  spec.options = ToWireOptions(options);
  if (request.has_resume()) {
    const v1::ResumePoint& resume = request.resume();
    const int64_t per_job = spec.max_transitions_per_job();
    if (request.model().find('@') == std::string::npos) {
      return absl::InvalidArgumentError(
          "resume: model must be name@version, the version the interrupted stream reported");
    }
    if (resume.job() < 0 || resume.job() >= kMaxJobIndex || resume.stream_offset() < 0 ||
        resume.stream_offset() >= request.num_transitions()) {
      return absl::InvalidArgumentError(
          absl::StrCat("resume: job must be in [0, ", kMaxJobIndex,
                       ") and stream_offset in [0, num_transitions = ", request.num_transitions(),
                       "), got job ", resume.job(), ", stream_offset ", resume.stream_offset()));
    }
    if (resume.stream_offset() / per_job > resume.job() ||
        (resume.job() == 0 && resume.stream_offset() != 0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "resume: stream_offset ", resume.stream_offset(), " cannot precede job ", resume.job(),
          ": ", resume.job(), " jobs yield at most ", per_job, " transitions each"));
    }
    spec.first_job = resume.job();
    spec.first_stream_offset = resume.stream_offset();
  }
  return spec;
}

}  // namespace rtdiff::server
