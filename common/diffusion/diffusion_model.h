// DiffusionModel: a trained (or freshly initialised) conditional diffusion model over trajectory
// windows — the denoiser network, its EDM settings and the data normaliser — with a torch-free API.
//
// Sample() takes raw conditioning states and returns raw (denormalised) samples. For the reverse
// and forward directions the state of column 0 equals the given condition bit for bit.
// Randomness: the initial noise and the churn noise come from generators seeded with
// MixSeed(seed, 1) and MixSeed(seed, 2), so (model, seed, options, rows) fixes the output on a
// given thread configuration.
//
// Thread-safety: Sample() and the accessors are const and may run concurrently. LoadWeights()
// and training (through the internal access in diffusion_model_internal.h) must not overlap them.
#ifndef RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_H_
#define RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/data/dataset.h"
#include "common/model/diffusion_config.h"
#include "common/model/normalizer.h"

namespace rtdiff {

class DiffusionModel {
 public:
  // Builds a model with weights initialised from `init_seed`. INVALID_ARGUMENT naming the field
  // when the spec or the statistics are inconsistent.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<DiffusionModel>> Create(
      const ModelSpec& spec, const NormalizerStats& stats, uint64_t init_seed);
  ~DiffusionModel();
  DiffusionModel(const DiffusionModel&) = delete;
  DiffusionModel& operator=(const DiffusionModel&) = delete;

  const ModelSpec& spec() const;
  const Normalizer& normalizer() const;
  int64_t num_parameters() const;

  struct SampleOptions {
    int64_t steps = 0;  // Heun steps; 0 = spec().edm.sampling_steps
    uint64_t seed = 0;
    // Optional standard-normal initial noises [rows, sample_dim] (e.g. from noise control);
    // when null they are drawn from the seed. Not owned.
    const FloatMatrix* initial_noise = nullptr;
    // Noise-control the churn noise in runs of this many rows (HeunSamplerInputs::noise_group).
    int64_t noise_group = 0;
    const std::atomic<bool>* cancel = nullptr;      // checked before every step; not owned
    std::function<void(int64_t, int64_t)> on_step;  // (steps done, steps)
  };

  // `conditions` holds one raw state per sample, [rows, cond_dim]; an unconditional model takes
  // [rows, 0]. Returns [rows, sample_dim] raw samples; CANCELLED if cancelled; INVALID_ARGUMENT
  // on a shape mismatch or non-finite input; INTERNAL if LibTorch fails.
  [[nodiscard]] absl::StatusOr<FloatMatrix> Sample(const FloatMatrix& conditions,
                                                   const SampleOptions& options) const;

  // Standard-normal initial noise [rows, sample_dim] exactly as Sample() would draw it for `seed`.
  FloatMatrix DrawInitialNoise(int64_t rows, uint64_t seed) const;

  // The denoiser's weights (EMA weights after training) in LibTorch's archive format.
  [[nodiscard]] absl::Status SaveWeights(const std::string& path) const;
  // Loads weights saved by SaveWeights into this model. FAILED_PRECONDITION naming `path` when the
  // file is unreadable or a tensor is missing or has a shape other than this spec's; the model's
  // weights are then unspecified and it should be discarded (LoadCheckpoint does).
  [[nodiscard]] absl::Status LoadWeights(const std::string& path);

 private:
  struct Impl;
  explicit DiffusionModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  friend struct DiffusionModelAccess;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_H_
