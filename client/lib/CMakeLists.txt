# The C++ client library of rtdiff.v1.SynthesisService.
rtdiff_cc_library(NAME rtdiff_client
  SRCS synthesis_client.cc
  PUBLIC_DEPS rtdiff::data rtdiff::synthesis_options rtdiff::transport
  DEPS rtdiff::wire rtdiff::base spdlog::spdlog)
