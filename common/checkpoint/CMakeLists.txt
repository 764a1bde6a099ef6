# Checkpoint directories (manifest, weights, state pool, loss log), verified by sha256: the
# torch-free manifest part (the coordinator's), then the part that saves and loads the weights.
rtdiff_cc_library(NAME rtdiff_checkpoint_manifest
  SRCS checkpoint_manifest.cc
  PUBLIC_DEPS rtdiff::data rtdiff::model
  DEPS rtdiff::base nlohmann_json::nlohmann_json)

rtdiff_cc_library(NAME rtdiff_checkpoint
  SRCS checkpoint.cc
  PUBLIC_DEPS rtdiff::base rtdiff::model rtdiff::checkpoint_manifest rtdiff::diffusion)
