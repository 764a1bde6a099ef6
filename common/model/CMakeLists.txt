# What a diffusion model is, torch-free: trajectory windows, their encoding, the normalizer, the
# configuration and the training summary (what a checkpoint manifest records).
rtdiff_cc_library(NAME rtdiff_model
  SRCS trajectory_windows.cc window_encoding.cc normalizer.cc diffusion_config.cc
  PUBLIC_DEPS rtdiff::data
  DEPS rtdiff::base)
