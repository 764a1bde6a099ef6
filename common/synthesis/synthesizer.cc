#include "common/synthesis/synthesizer.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/diffusion/noise_control.h"
#include "common/ood/length_control.h"
#include "common/synthesis/job_contract.h"

namespace rtdiff {
namespace {

// Row r of `batch`; the timeout marks the last transition of a trajectory that does not end in a
// terminal state.
void SetTransition(TransitionBatch& batch, int64_t r, const float* obs, const float* action,
                   float reward, const float* next_obs, bool terminal, bool last) {
  const int64_t ds = batch.observations.cols, da = batch.actions.cols;
  std::memcpy(batch.observations.row(r), obs, sizeof(float) * ds);
  if (da > 0) std::memcpy(batch.actions.row(r), action, sizeof(float) * da);
  std::memcpy(batch.next_observations.row(r), next_obs, sizeof(float) * ds);
  batch.rewards[r] = reward;
  batch.terminals[r] = terminal ? 1 : 0;
  batch.timeouts[r] = last && !terminal ? 1 : 0;
}

}  // namespace

absl::StatusOr<std::unique_ptr<Synthesizer>> Synthesizer::Create(
    std::shared_ptr<const DiffusionModel> model, std::shared_ptr<const OodDetector> detector,
    std::shared_ptr<const StatePool> pool, const SynthesisOptions& options) {
  RTDIFF_RETURN_IF_ERROR(ValidateSynthesisOptions(options));
  if (model == nullptr) return absl::InvalidArgumentError("no model");
  const WindowLayout& layout = model->spec().layout;
  if (options.ood_truncation && detector == nullptr) {
    return OodDetectorMissingError("the checkpoint");
  }
  if (layout.direction != Direction::kTransition) {
    if (pool == nullptr || pool->states.rows == 0) {
      return absl::FailedPreconditionError("the checkpoint's state pool is empty");
    }
    if (pool->states.cols != layout.obs_dim) {
      return absl::FailedPreconditionError(absl::StrCat("state pool has ", pool->states.cols,
                                                        " columns, the model's obs_dim is ",
                                                        layout.obs_dim));
    }
  }
  std::optional<EnvReward> env_reward;
  if (options.rewards == RewardSource::kEnv) {
    absl::StatusOr<EnvReward> reward = EnvReward::ForEnv(model->spec().env_name);
    if (!reward.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("rewards = env: ", reward.status().message()));
    }
    env_reward = *std::move(reward);
  }
  return std::unique_ptr<Synthesizer>(new Synthesizer(
      std::move(model), std::move(detector), std::move(pool), options, std::move(env_reward)));
}

absl::StatusOr<TransitionBatch> Synthesizer::RunJob(uint64_t request_seed, int64_t job_index,
                                                    const std::atomic<bool>* cancel,
                                                    std::atomic<int64_t>* steps_done) const {
  const uint64_t job_seed = JobSeed(request_seed, job_index);
  const int64_t k = options_.states_per_job;
  const int64_t ds = model_->spec().layout.obs_dim;
  FloatMatrix states(k, ds);
  std::vector<uint8_t> terminal(static_cast<size_t>(k), 0);
  if (pool_ != nullptr && pool_->states.rows > 0) {
    const std::vector<int64_t> rows = PoolStateRows(job_seed, k, pool_->states.rows);
    for (int64_t i = 0; i < k; ++i) {
      const int64_t row = rows[static_cast<size_t>(i)];
      std::memcpy(states.row(i), pool_->states.row(row), sizeof(float) * ds);
      terminal[i] = pool_->terminal.empty() ? 0 : pool_->terminal[row];
    }
  }
  return RunJobFromStates(job_seed, job_index, states, terminal, cancel, steps_done);
}

absl::StatusOr<TransitionBatch> Synthesizer::RunJobFromStates(
    uint64_t job_seed, int64_t job_index, const FloatMatrix& states,
    const std::vector<uint8_t>& terminal, const std::atomic<bool>* cancel,
    std::atomic<int64_t>* steps_done) const {
  const WindowLayout& layout = model_->spec().layout;
  const int64_t ds = layout.obs_dim, da = layout.action_dim, width = layout.column_width();
  const int64_t k = states.rows, n = options_.noises_per_state, rows = k * n;
  if (states.cols != ds || static_cast<int64_t>(terminal.size()) != k || k == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("initial states must be [K, ", ds, "] with K > 0 terminal flags, got [",
                     states.rows, ", ", states.cols, "] and ", terminal.size(), " flags"));
  }
  // Conditions: each state repeated n times (row = state·n + noise).
  const bool conditional = layout.cond_dim() > 0;
  FloatMatrix conditions(rows, layout.cond_dim());
  if (conditional) {
    for (int64_t r = 0; r < rows; ++r)
      std::memcpy(conditions.row(r), states.row(r / n), sizeof(float) * ds);
  }
  FloatMatrix noise = model_->DrawInitialNoise(rows, job_seed);
  if (options_.noise_control) {
    for (int64_t s = 0; s < k; ++s) ControlNoiseGroup(noise, s * n, n);
  }
  DiffusionModel::SampleOptions sample_options;
  sample_options.steps = options_.sampling_steps;
  sample_options.seed = job_seed;
  sample_options.initial_noise = &noise;
  // The churn noise of one state's n rows is spread apart every step, as its initial noise was.
  if (options_.noise_control) sample_options.noise_group = n;
  sample_options.cancel = cancel;
  if (steps_done != nullptr) {
    sample_options.on_step = [steps_done](int64_t done, int64_t) { steps_done->store(done); };
  }
  RTDIFF_ASSIGN_OR_RETURN(FloatMatrix x, model_->Sample(conditions, sample_options));

  auto state_at = [&](int64_t r, int64_t column) { return x.row(r) + column * width; };
  if (layout.direction == Direction::kTransition) {
    std::vector<double> d_s, d_next;
    if (options_.ood_truncation) {
      FloatMatrix s(rows, ds), next(rows, ds);
      for (int64_t r = 0; r < rows; ++r) {
        std::memcpy(s.row(r), x.row(r), sizeof(float) * ds);
        std::memcpy(next.row(r), x.row(r) + width, sizeof(float) * ds);
      }
      d_s = detector_->NormalizedDistance(s);
      d_next = detector_->NormalizedDistance(next);
    }
    std::vector<TrajectoryRecord> records;
    records.reserve(static_cast<size_t>(rows));
    int64_t total = 0;
    for (int64_t r = 0; r < rows; ++r) {
      TrajectoryRecord rec{job_index, job_seed, r / n, r % n, 1, total, -1.0f};
      if (options_.ood_truncation) {
        const double worst = std::max(d_s[r], d_next[r]);
        if (worst > options_.dis_m) {
          rec.length = 0;
          rec.cut_distance = static_cast<float>(worst);
        }
      }
      total += rec.length;
      records.push_back(rec);
    }
    TransitionBatch batch = TransitionBatch::Sized(ds, da, total);
    for (int64_t r = 0; r < rows; ++r) {
      const TrajectoryRecord& rec = records[static_cast<size_t>(r)];
      if (rec.length == 1) {
        const float* row = x.row(r);
        SetTransition(batch, rec.first_transition, row, row + ds, row[ds + da], row + width,
                      row[width + ds] > 0.5f, true);
      }
    }
    batch.trajectories = std::move(records);
    LabelEnvRewards(batch);
    return batch;
  }

  const int64_t horizon = layout.horizon;
  std::vector<double> distances;  // [rows, L]: d of columns 1..L
  if (options_.ood_truncation) {
    FloatMatrix generated(rows * horizon, ds);
    for (int64_t r = 0; r < rows; ++r) {
      for (int64_t i = 1; i <= horizon; ++i) {
        std::memcpy(generated.row(r * horizon + i - 1), state_at(r, i), sizeof(float) * ds);
      }
    }
    distances = detector_->NormalizedDistance(generated);
  }
  const bool reverse = layout.direction == Direction::kReverse;
  std::vector<TrajectoryRecord> records;
  records.reserve(static_cast<size_t>(rows));
  int64_t total = 0;
  std::vector<double> d(static_cast<size_t>(horizon + 1), 0.0);  // d(s0) is not used
  for (int64_t r = 0; r < rows; ++r) {
    TrajectoryRecord rec{job_index, job_seed, r / n, r % n, horizon, total, -1.0f};
    if (options_.ood_truncation) {
      std::copy_n(distances.begin() + r * horizon, horizon, d.begin() + 1);
      rec.length = TruncatedLength(d, options_.dis_m);
      if (rec.length < horizon) rec.cut_distance = static_cast<float>(d[rec.length + 1]);
    }
    total += rec.length;
    records.push_back(rec);
  }
  TransitionBatch batch = TransitionBatch::Sized(ds, da, total);
  for (int64_t r = 0; r < rows; ++r) {
    const TrajectoryRecord& rec = records[static_cast<size_t>(r)];
    const bool s0_terminal = terminal[r / n] != 0;
    for (int64_t t = 0; t < rec.length; ++t) {
      // Time order: reverse emits i = l..1 (column i → column i−1); forward i = 0..l−1.
      const int64_t from = reverse ? rec.length - t : t;
      const int64_t to = reverse ? from - 1 : from + 1;
      const float* col = state_at(r, from);
      const bool terminal_flag = reverse && from == 1 && s0_terminal;
      SetTransition(batch, rec.first_transition + t, col, col + ds, col[ds + da], state_at(r, to),
                    terminal_flag, t + 1 == rec.length);
    }
  }
  batch.trajectories = std::move(records);
  LabelEnvRewards(batch);
  return batch;
}

void Synthesizer::LabelEnvRewards(TransitionBatch& batch) const {
  if (!env_reward_.has_value()) return;
  for (int64_t r = 0; r < batch.size(); ++r) {
    batch.rewards[r] = static_cast<float>((*env_reward_)(
        batch.observations.row(r), batch.actions.row(r), batch.next_observations.row(r)));
  }
}

absl::StatusOr<TransitionBatch> Synthesizer::Synthesize(
    int64_t num_transitions, uint64_t request_seed,
    const std::function<void(int64_t, int64_t)>& progress, const std::atomic<bool>* cancel) const {
  if (num_transitions <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_transitions must be > 0, got ", num_transitions));
  }
  const WindowLayout& layout = model_->spec().layout;
  TransitionBatch out = TransitionBatch::Empty(layout.obs_dim, layout.action_dim);
  int64_t barren = 0;
  for (int64_t job = 0; out.size() < num_transitions; ++job) {
    RTDIFF_ASSIGN_OR_RETURN(TransitionBatch batch, RunJob(request_seed, job, cancel));
    barren = batch.size() == 0 ? barren + 1 : 0;
    if (barren >= kMaxBarrenJobs) return BarrenJobsError(barren);
    out.Append(batch, RowsKept(batch.size(), out.size(), num_transitions));
    if (progress) progress(out.size(), num_transitions);
  }
  return out;
}

}  // namespace rtdiff

namespace rtdiff {

bool HasOodDetector(const Checkpoint& checkpoint) {
  const std::vector<std::string>& extras = checkpoint.extra_files;
  return std::find(extras.begin(), extras.end(), kOodDetectorFile) != extras.end();
}

absl::StatusOr<std::shared_ptr<const OodDetector>> LoadOodDetector(const Checkpoint& checkpoint) {
  if (!HasOodDetector(checkpoint)) return std::shared_ptr<const OodDetector>();
  RTDIFF_ASSIGN_OR_RETURN(
      std::unique_ptr<OodDetector> detector,
      OodDetector::Load((std::filesystem::path(checkpoint.dir) / kOodDetectorFile).string(),
                        checkpoint.model->spec().layout.obs_dim));
  return std::shared_ptr<const OodDetector>(std::move(detector));
}

absl::StatusOr<std::unique_ptr<Synthesizer>> MakeSynthesizer(Checkpoint checkpoint,
                                                             const SynthesisOptions& options) {
  RTDIFF_ASSIGN_OR_RETURN(std::shared_ptr<const OodDetector> detector, LoadOodDetector(checkpoint));
  if (detector == nullptr && options.ood_truncation) {
    return OodDetectorMissingError(absl::StrCat("checkpoint ", checkpoint.dir));
  }
  std::shared_ptr<const DiffusionModel> model(std::move(checkpoint.model));
  auto pool = std::make_shared<const StatePool>(std::move(checkpoint.pool));
  return Synthesizer::Create(std::move(model), std::move(detector), std::move(pool), options);
}

}  // namespace rtdiff
