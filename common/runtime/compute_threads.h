// Compute threads: how many threads LibTorch and the BLAS under it use, set once at program start.
//
// On CPU the denoiser's cost is sgemm, which LibTorch hands to the BLAS. Debian's LibTorch runs on
// OpenBLAS (pthread build), and OpenBLAS keeps its OWN pool of worker threads, independent of
// LibTorch's OpenMP intra-op pool. If both pools are sized to the cores, they fight: after every
// matrix product OpenBLAS's workers spin-wait on the cores, while LibTorch's OpenMP team runs the
// element-wise passes (bias, ReLU, EDM arithmetic) and then spin-waits itself during the next
// product. Measured with `rtdiff bench sampler` (docs/performance.md; 2-core AMD EPYC, W=1024,
// depth 6, batch 256; roof = torch::mm at the same shapes in the same run):
//
//   LibTorch intra-op 1, OpenBLAS 2:  sampler at 0.88-0.93 of the roof, 134-161 GFLOP/s
//   LibTorch intra-op 2, OpenBLAS 2:  0.34 (what an unconfigured program gets on 2 cores)
//   the same with OMP_WAIT_POLICY=passive:  0.90 (so the loss is OpenMP spin-waiting)
//   LibTorch intra-op 1, OpenBLAS 1:  89 GFLOP/s (one core's worth)
//   training step (loss, backward, AdamW) vs the roof: intra-op 1: 0.67; intra-op 2: 0.42;
//   intra-op 2 with OMP_WAIT_POLICY=passive: 0.64 — so intra-op 1 suits training too.
//
// So ConfigureComputeThreads(n) gives all n threads to the BLAS and runs LibTorch's own kernels on
// the calling thread:
//   - sgemm runs on OpenBLAS (openblas_set_num_threads is loaded, found with dlsym so any BLAS
//     links, AND the object providing sgemm_ is OpenBLAS's — Debian's LibTorch always loads
//     libopenblas.so.0 but takes sgemm_ from libblas.so.3, which update-alternatives may point at
//     the reference BLAS): openblas_set_num_threads(n); at::set_num_threads(1).
//   - Any other BLAS (MKL follows at::set_num_threads; the reference BLAS is single-threaded):
//       at::set_num_threads(n).
//   - at::set_num_interop_threads(1) on the first call (rtdiff uses no inter-op parallelism, and
//     LibTorch allows setting it only once, before any parallel work).
// Several threads sampling at once in one process all call into the one OpenBLAS pool; that case
// is not measured here.
//
// Thread-safety: call ConfigureComputeThreads once, at program start, before any other thread uses
// LibTorch. The query functions may be called from any thread.
#ifndef RTDIFF_COMMON_RUNTIME_COMPUTE_THREADS_H_
#define RTDIFF_COMMON_RUNTIME_COMPUTE_THREADS_H_

#include <string>

#include "absl/status/status.h"

namespace rtdiff {

// Sets LibTorch's and the BLAS's thread counts as described above. `threads` <= 0 means the
// number of online cores. INVALID_ARGUMENT when `threads` is above 1024; INTERNAL if LibTorch
// rejects the setting. Calling it again changes the intra-op and BLAS counts only.
[[nodiscard]] absl::Status ConfigureComputeThreads(int threads);

// The threads the last ConfigureComputeThreads(n) asked for (n resolved to cores when <= 0), or
// 0 when it has not been called.
int ConfiguredComputeThreads();

// OpenBLAS's current thread count, or -1 when sgemm does not run on OpenBLAS.
int BlasThreadCount();

// A one-line description of the BLAS LibTorch runs on, for logs and benchmarks, e.g.
// "OpenBLAS 0.3.21 DYNAMIC_ARCH NO_AFFINITY Zen MAX_THREADS=64 (pthread), 2 threads", or
// "unknown BLAS (sgemm_ from /usr/lib/x86_64-linux-gnu/blas/libblas.so.3, not OpenBLAS) —
// reference BLAS is ~40x slower, install libopenblas0-pthread".
std::string BlasDescription();

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_RUNTIME_COMPUTE_THREADS_H_
