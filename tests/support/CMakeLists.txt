# Shared by the tests that run servers: HTTP and health probes on loopback.
rtdiff_cc_library(NAME rtdiff_test_support
  SRCS probes.cc
  PUBLIC_DEPS rtdiff_process gRPC::grpc++)

# Running the built `rtdiff` binary from CLI tests.
rtdiff_cc_library(NAME rtdiff_cli_runner SRCS cli_runner.cc)
target_compile_definitions(rtdiff_cli_runner PRIVATE RTDIFF_BINARY_DIR="${PROJECT_BINARY_DIR}")
