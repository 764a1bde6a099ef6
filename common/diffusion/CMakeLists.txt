# The diffusion engine (LibTorch CPU): denoiser, EDM sampler with noise control, model, trainer.
# Torch stays out of every header but denoiser.h / edm.h / diffusion_model_internal.h.
rtdiff_cc_library(NAME rtdiff_diffusion
  SRCS noise_control.cc denoiser.cc edm.cc diffusion_model.cc trainer.cc
  PUBLIC_DEPS rtdiff::data rtdiff::model ${TORCH_LIBRARIES}
  DEPS rtdiff::base)
