# Judging synthetic data against its dataset (docs/algorithm.md §7): KS, correlations, model error against
# the real simulator, transition types, trajectory lengths; simulator correction. Torch-free header.
rtdiff_cc_library(NAME rtdiff_analysis
  SRCS synthesis_analysis.cc simulator_correction.cc
  PUBLIC_DEPS rtdiff::data rtdiff::env_spec rtdiff::env rtdiff::ood rtdiff::synthesis_options
  DEPS rtdiff::base)
