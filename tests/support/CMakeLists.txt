# Shared by the tests that run servers: HTTP and health probes on loopback.
rtdiff_cc_library(NAME rtdiff_test_support
  SRCS probes.cc
  PUBLIC_DEPS rtdiff_process gRPC::grpc++)
