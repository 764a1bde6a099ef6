# Benchmarks: measurement tools behind `rtdiff bench …`, reporting ratios measured in one run.
rtdiff_cc_library(NAME rtdiff_bench
  SRCS sampler_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff_diffusion rtdiff_compute absl::strings)

rtdiff_cc_library(NAME rtdiff_service_bench
  SRCS service_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff_client rtdiff_synthesis rtdiff_checkpoint rtdiff_compute rtdiff_process absl::strings)

rtdiff_cc_library(NAME rtdiff_agent_bench
  SRCS agent_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff_agent rtdiff_compute absl::strings)
