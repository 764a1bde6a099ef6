# What a synthesis request may set (torch-free: the coordinator validates requests with it), then
# the synthesizer: reverse sampling, OOD truncation, noise control, rewards.
rtdiff_cc_library(NAME rtdiff_synthesis_options SRCS synthesis_options.cc
  PUBLIC_DEPS absl::status absl::statusor
  DEPS absl::strings absl::str_format)

# The job contract (torch-free; the coordinator and the synthesizer split a request with it).
rtdiff_cc_library(NAME rtdiff_job_contract SRCS job_contract.cc
  PUBLIC_DEPS rtdiff::data absl::status absl::statusor
  DEPS rtdiff::base absl::strings)

rtdiff_cc_library(NAME rtdiff_synthesis
  SRCS synthesizer.cc
  PUBLIC_DEPS rtdiff::data rtdiff::checkpoint rtdiff::ood rtdiff::diffusion rtdiff::env_spec
              rtdiff::synthesis_options
  DEPS rtdiff::base rtdiff::job_contract)
