# Engine ↔ wire conversions and the absl ↔ gRPC status edge, shared by the coordinator, the
# workers and the client library. Torch-free.
rtdiff_cc_library(NAME rtdiff_wire
  SRCS wire_format.cc job_assignment.cc job_messages.cc
  PUBLIC_DEPS rtdiff::proto rtdiff::data rtdiff::job_contract rtdiff::synthesis_options gRPC::grpc++
              absl::status)

# TLS or plaintext for every gRPC server and channel, and peer identities (common/rpc/transport.h).
rtdiff_cc_library(NAME rtdiff_transport
  SRCS transport.cc
  PUBLIC_DEPS rtdiff::base gRPC::grpc++ absl::status absl::strings
  DEPS spdlog::spdlog)
