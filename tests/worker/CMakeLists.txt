# A test double: an in-process fake WorkerGateway.
rtdiff_cc_library(NAME rtdiff_worker_test_support
  SRCS fake_coordinator.cc
  PUBLIC_DEPS rtdiff::proto rtdiff::checkpoint gRPC::grpc++ absl::statusor absl::synchronization
              absl::flat_hash_map absl::time)

rtdiff_cc_test(NAME worker_metrics_test SRCS worker_metrics_test.cc DEPS rtdiff::worker_lib LABELS fast)
rtdiff_cc_test(NAME job_runner_test SRCS job_runner_test.cc
  DEPS rtdiff::scratch_dir rtdiff::worker_lib rtdiff::worker_test_support rtdiff::checkpoint_fixture LABELS fast)
rtdiff_cc_test(NAME checkpoint_cache_test SRCS checkpoint_cache_test.cc
  DEPS rtdiff::scratch_dir rtdiff::worker_lib rtdiff::worker_test_support rtdiff::checkpoint_fixture LABELS fast)
rtdiff_cc_test(NAME coordinator_session_test SRCS coordinator_session_test.cc
  DEPS rtdiff::scratch_dir rtdiff::worker_lib rtdiff::worker_test_support rtdiff::checkpoint_fixture LABELS fast)
rtdiff_cc_test(NAME worker_main_test SRCS worker_main_test.cc
  DEPS rtdiff::scratch_dir rtdiff::worker_lib rtdiff::worker_test_support rtdiff::test_support LABELS slow)
add_dependencies(worker_main_test rtdiff-worker)
target_compile_definitions(worker_main_test PRIVATE
  RTDIFF_WORKER_BINARY="$<TARGET_FILE:rtdiff-worker>")
# The Worker object in the test's process beside an in-process Coordinator.
rtdiff_cc_test(NAME worker_test SRCS worker_test.cc
  DEPS rtdiff::worker_lib rtdiff::server rtdiff::client rtdiff::checkpoint rtdiff::checkpoint_fixture
       rtdiff::scratch_dir
  LABELS slow TIMEOUT 120)
