// Sampler benchmark (docs/performance.md): how close the Heun sampler runs to the machine's own
// sgemm rate.
//
// One RunSamplerBenchmark call, in one process and one run, measures:
//   1. Sampling: a random-init reverse-direction DiffusionModel (Maze2D dims by default) samples
//      `batch` trajectories with DiffusionModel::Sample() for `steps` Heun steps. The network runs
//      2 evaluations per step except the last (σ_next = 0): evaluations = 2·steps − 1.
//      gflops = evaluations · 2 · MacsPerRow · batch / seconds, counting only the network's
//      matrix products (the EDM arithmetic, bias, ReLU and Fourier features count as 0 FLOPs, so
//      their time shows up as a lower ratio).
//   2. The roof: torch::mm at the same shapes — for every (in, out) of LinearShapes(), one
//      mm_out into a preallocated output, repeated `evaluations` times, at the same FLOP count.
//      Timed in three operand layouts (MmLayout), which OpenBLAS runs at different speeds;
//      mm_gflops is the fastest, so the roof is the best sgemm rate at these shapes, not merely
//      the rate of the layout the network happens to use.
//   roof_ratio = gflops / mm_gflops.
// Every timing is repeated `repeats` times, sampling and mm interleaved so that both see the same
// machine load, and the BEST (fastest) repeat of each is reported: on a shared machine the best
// repeat is the one least disturbed by other processes.
//
// Optional extras, in the same run and with the same FLOP accounting:
//   formulations  ways to compute one forward pass at `batch` (the shipped ForwardInference, the
//                 autograd forward(), and raw re-implementations varying the operand layout, the
//                 bias folding, the ReLU kernel, pre-transposed weights, and a bare mm chain as a
//                 bound), plus one mm pass over LinearShapes() in each layout. These are timed ONE
//                 forward pass at a time, round-robin for repeats · evaluations rounds, best of
//                 each; their roof_ratio is against the fastest one-pass mm timed in those rounds
//                 (short units see less of other processes' load than whole sampling runs do).
//   training      optimiser steps at `batch` (the trainer's step: zero_grad, EDM loss, backward,
//                 gradient clipping, AdamW), best of repeats · training_steps single steps,
//                 counted as 3 × the forward MACs (forward, input gradients, weight gradients)
//                 and compared with mm_gflops.
//
// The benchmark uses LibTorch's and the BLAS's thread settings as they are (see
// common/runtime/compute_threads.h); `intra_op_threads` overrides LibTorch's for the run only.
// This is a measurement tool, not a test: nothing here asserts a speed.
//
// Thread-safety: run one benchmark at a time per process (it changes global thread settings when
// `intra_op_threads` > 0, and concurrent work would distort its timings).
#ifndef RTDIFF_CLIENT_BENCH_SAMPLER_BENCHMARK_H_
#define RTDIFF_CLIENT_BENCH_SAMPLER_BENCHMARK_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

struct SamplerBenchOptions {
  int64_t width = 1024;        // denoiser width W
  int64_t depth = 6;           // residual blocks
  int64_t batch = 256;         // trajectories sampled together (B)
  int64_t horizon = 32;        // L: a trajectory holds L + 1 steps
  int64_t obs_dim = 4;         // Maze2D state
  int64_t action_dim = 2;      // Maze2D action
  int64_t steps = 8;           // Heun steps per sampling run (the model's default is 128)
  int64_t repeats = 3;         // timings of each measurement; the fastest is reported
  uint64_t seed = 0;           // weights, conditions and noise
  bool formulations = false;   // also time alternative forward-pass formulations
  bool training = false;       // also time training steps
  int64_t training_steps = 5;  // optimiser steps timed per repeat
  int intra_op_threads = 0;    // > 0: LibTorch intra-op threads for this run (then restored)
};

// How the roof's products are laid out; W is [out, in] as torch::nn::Linear stores it.
enum class MmLayout {
  kRowMajor,  // y[B, out] = x[B, in] · Wᵀ with Wᵀ a transposed view (what Linear computes)
  kPretransposed,  // the same with Wᵀ a contiguous copy
  kFeatureMajor,   // yᵀ[out, B] = W · xᵀ[in, B]
};
std::string MmLayoutName(MmLayout layout);

struct MmLayoutTiming {
  MmLayout layout = MmLayout::kRowMajor;
  double gflops = 0;
};

// One alternative formulation of the forward pass, timed in the same run as the roof.
struct FormulationTiming {
  std::string name;
  double ms_per_eval = 0;  // best time of one forward pass at `batch`
  double gflops = 0;       // 2 · MacsPerRow · batch / (ms_per_eval / 1000) / 1e9
  double roof_ratio = 0;   // vs the faster one-pass mm timed in the same rounds
};

struct SamplerBenchResult {
  SamplerBenchOptions options;
  int64_t sample_dim = 0;                  // (L+1)·(ds+da+1)
  int64_t macs_per_row = 0;                // one forward pass, one row
  int64_t evaluations = 0;                 // network evaluations per sampling run: 2·steps − 1
  double seconds = 0;                      // best time of one sampling run
  double mm_seconds = 0;                   // best time of `evaluations` mm passes, fastest layout
  double gflops = 0;                       // sampler, network matrix products only
  std::vector<MmLayoutTiming> mm_layouts;  // every layout's rate
  double mm_gflops = 0;                    // the roof: the fastest layout's rate
  double roof_ratio = 0;                   // gflops / mm_gflops
  double trajectories_per_s = 0;           // batch / seconds, at `steps` Heun steps
  // batch / (seconds / evaluations · 255): the same per-evaluation cost at the model's default
  // 128 steps (2·128 − 1 = 255 evaluations).
  double trajectories_per_s_at_128_steps = 0;
  int threads = 0;                              // ConfiguredComputeThreads() (0: never configured)
  int torch_intra_op_threads = 0;               // at::get_num_threads() during the run
  int blas_threads = 0;                         // BlasThreadCount() (-1: not OpenBLAS)
  std::string blas;                             // BlasDescription()
  std::vector<FormulationTiming> formulations;  // empty unless options.formulations
  // Training (zero unless options.training): best time of one optimiser step.
  double training_step_seconds = 0;
  double training_gflops = 0;      // 3 · 2 · MacsPerRow · batch / training_step_seconds
  double training_roof_ratio = 0;  // training_gflops / mm_gflops
};

// Runs the benchmark. INVALID_ARGUMENT naming the option when a size is < 1 (obs_dim, width,
// depth, batch, horizon, steps, repeats, training_steps) or action_dim < 0; RESOURCE_EXHAUSTED or
// INTERNAL when the model cannot be built or LibTorch fails.
[[nodiscard]] absl::StatusOr<SamplerBenchResult> RunSamplerBenchmark(
    const SamplerBenchOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_BENCH_SAMPLER_BENCHMARK_H_
