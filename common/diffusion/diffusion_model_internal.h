// Internal: access to a DiffusionModel's LibTorch network for the trainer and benchmarks.
// Not for use outside the engine.
#ifndef RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_INTERNAL_H_
#define RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_INTERNAL_H_

#include "common/diffusion/denoiser.h"
#include "common/diffusion/diffusion_model.h"

namespace rtdiff {

struct DiffusionModelAccess {
  static Denoiser& Net(DiffusionModel& model);
  static const Denoiser& Net(const DiffusionModel& model);
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DIFFUSION_DIFFUSION_MODEL_INTERNAL_H_
