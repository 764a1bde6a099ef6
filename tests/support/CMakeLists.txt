# Shared by the tests that run servers: HTTP and health probes on loopback.
rtdiff_cc_library(NAME rtdiff_test_support
  SRCS probes.cc
  PUBLIC_DEPS rtdiff::runtime gRPC::grpc++)

# Running the built `rtdiff` binary from CLI tests.
rtdiff_cc_library(NAME rtdiff_cli_runner SRCS cli_runner.cc)
target_compile_definitions(rtdiff_cli_runner PRIVATE RTDIFF_CLI_BINARY="$<TARGET_FILE:rtdiff>")

# The KS p-value of the statistics of common/base/statistics.h.
rtdiff_cc_library(NAME rtdiff_ks_pvalue SRCS ks_pvalue.cc)

# Valid model inputs for tests that build an untrained DiffusionModel.
rtdiff_cc_library(NAME rtdiff_model_fixtures SRCS model_fixtures.cc PUBLIC_DEPS rtdiff::model)

# A tiny real checkpoint (worker, CLI and server tests) and per-test scratch directories.
rtdiff_cc_library(NAME rtdiff_checkpoint_fixture SRCS checkpoint_fixture.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff::base rtdiff::checkpoint)
rtdiff_cc_library(NAME rtdiff_scratch_dir SRCS scratch_dir.cc DEPS GTest::gtest)
