// Synthesizer: RTDiff's generation job (docs/algorithm.md §2, §5, §6) — the unit of work the
// service distributes.
//
// A job j of a request with seed S has job seed JobSeed(S, j). It draws K initial states from
// the checkpoint's state pool (or takes them explicitly; both as common/synthesis/job_contract.h
// says, the contract the service splits requests by), gives each n initial noises (spread apart by
// noise control), samples K·n windows, cuts each where it leaves the data (OOD length control)
// and maps it to transitions, denormalised:
//   reverse     (s_{-i}, a_{-i}, r_{-i}, s_{-i+1}) for i = l..1, in time order (the last one ends
//               at s0); terminal only for i = 1 and only when s0 was terminal in the data;
//   forward     (s_i, a_i, r_i, s_{i+1}) for i = 0..l−1, cut at the first s_{l+1} past dis_M;
//   transition  the sampled (s, a, r, s', terminal) row, dropped when s or s' is past dis_M.
// The last transition of every trajectory carries `timeouts = 1` (unless terminal), so
// SplitEpisodes() recovers trajectories. Rewards are the model's (the paper's way) or, with
// RewardSource::kEnv, the environment's known reward of each transition's s (env_reward.h).
//
// A job's output depends only on (model, pool, detector, job seed, options) on a given thread
// configuration. Synthesize(N) runs jobs 0, 1, 2, … in order and cuts the last one so exactly N
// transitions come out (RowsKept), failing after kMaxBarrenJobs empty jobs in a row.
//
// Thread-safety: immutable after Create; RunJob/Synthesize are const and may run concurrently.
#ifndef RTDIFF_COMMON_SYNTHESIS_SYNTHESIZER_H_
#define RTDIFF_COMMON_SYNTHESIS_SYNTHESIZER_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/checkpoint/checkpoint.h"
#include "common/data/dataset.h"
#include "common/data/transition_batch.h"
#include "common/diffusion/diffusion_model.h"
#include "common/env/env_reward.h"
#include "common/ood/ood_detector.h"
#include "common/synthesis/synthesis_options.h"

namespace rtdiff {

class Synthesizer {
 public:
  // `detector` may be null only when options.ood_truncation is false. The pool must be non-empty
  // for conditional models. FAILED_PRECONDITION when dims of the parts disagree, or when
  // options.rewards is kEnv and the model's environment has no known reward function.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<Synthesizer>> Create(
      std::shared_ptr<const DiffusionModel> model, std::shared_ptr<const OodDetector> detector,
      std::shared_ptr<const StatePool> pool, const SynthesisOptions& options);

  const SynthesisOptions& options() const { return options_; }
  const std::string& env_name() const { return model_->spec().env_name; }
  const DiffusionModel& model() const { return *model_; }
  // Windows sampled per job (K·n).
  int64_t rows_per_job() const { return options_.states_per_job * options_.noises_per_state; }

  // Job `job_index` of a request with `request_seed`. CANCELLED when `cancel` became true.
  // `steps_done` (optional, not owned) is set to the Heun steps done after every step.
  [[nodiscard]] absl::StatusOr<TransitionBatch> RunJob(
      uint64_t request_seed, int64_t job_index, const std::atomic<bool>* cancel,
      std::atomic<int64_t>* steps_done = nullptr) const;
  // A job from explicit initial states [K, obs_dim] with their terminal flags (for conditional
  // models; unconditional ones ignore states except for their count).
  [[nodiscard]] absl::StatusOr<TransitionBatch> RunJobFromStates(
      uint64_t job_seed, int64_t job_index, const FloatMatrix& states,
      const std::vector<uint8_t>& terminal, const std::atomic<bool>* cancel,
      std::atomic<int64_t>* steps_done = nullptr) const;

  // Exactly `num_transitions` (> 0) transitions from jobs 0, 1, … of `request_seed`. Fails with
  // FAILED_PRECONDITION when 100 consecutive jobs yield nothing (every trajectory cut at once).
  [[nodiscard]] absl::StatusOr<TransitionBatch> Synthesize(
      int64_t num_transitions, uint64_t request_seed,
      const std::function<void(int64_t, int64_t)>& progress, const std::atomic<bool>* cancel) const;

 private:
  Synthesizer(std::shared_ptr<const DiffusionModel> model,
              std::shared_ptr<const OodDetector> detector, std::shared_ptr<const StatePool> pool,
              const SynthesisOptions& options, std::optional<EnvReward> env_reward)
      : model_(std::move(model)),
        detector_(std::move(detector)),
        pool_(std::move(pool)),
        options_(options),
        env_reward_(std::move(env_reward)) {}

  // With options_.rewards == kEnv, replaces every reward by the environment's reward of its s.
  void LabelEnvRewards(TransitionBatch& batch) const;

  std::shared_ptr<const DiffusionModel> model_;
  std::shared_ptr<const OodDetector> detector_;
  std::shared_ptr<const StatePool> pool_;
  SynthesisOptions options_;
  std::optional<EnvReward> env_reward_;  // set when options_.rewards is kEnv
};

// Whether the checkpoint lists an OOD detector (ood_detector.bin).
bool HasOodDetector(const Checkpoint& checkpoint);
// The checkpoint's OOD detector, or nullptr when it lists none; errors of OodDetector::Load.
[[nodiscard]] absl::StatusOr<std::shared_ptr<const OodDetector>> LoadOodDetector(
    const Checkpoint& checkpoint);

// A synthesizer over a loaded checkpoint: its model, its state pool and, when the checkpoint has
// one, its OOD detector (FAILED_PRECONDITION when OOD truncation is asked for and there is none).
[[nodiscard]] absl::StatusOr<std::unique_ptr<Synthesizer>> MakeSynthesizer(
    Checkpoint checkpoint, const SynthesisOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_SYNTHESIS_SYNTHESIZER_H_
