# Shared by the tests that run servers: child processes, HTTP and health probes on loopback.
rtdiff_cc_library(NAME rtdiff_test_support
  SRCS child_process.cc probes.cc
  PUBLIC_DEPS gRPC::grpc++)
