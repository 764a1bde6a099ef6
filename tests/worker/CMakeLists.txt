# Test doubles: a tiny real checkpoint and an in-process fake WorkerGateway.
rtdiff_cc_library(NAME rtdiff_worker_test_support
  SRCS fake_coordinator.cc
  PUBLIC_DEPS rtdiff_proto rtdiff_checkpoint gRPC::grpc++ absl::statusor absl::synchronization
              absl::flat_hash_map absl::time)

rtdiff_cc_test(NAME job_messages_test SRCS job_messages_test.cc DEPS rtdiff_worker_lib)
rtdiff_cc_test(NAME worker_metrics_test SRCS worker_metrics_test.cc DEPS rtdiff_worker_lib)
rtdiff_cc_test(NAME job_runner_test SRCS job_runner_test.cc
  DEPS rtdiff_worker_lib rtdiff_worker_test_support)
rtdiff_cc_test(NAME checkpoint_cache_test SRCS checkpoint_cache_test.cc
  DEPS rtdiff_worker_lib rtdiff_worker_test_support)
rtdiff_cc_test(NAME coordinator_session_test SRCS coordinator_session_test.cc
  DEPS rtdiff_worker_lib rtdiff_worker_test_support)
rtdiff_cc_test(NAME worker_main_test SRCS worker_main_test.cc
  DEPS rtdiff_worker_lib rtdiff_worker_test_support rtdiff_test_support)
add_dependencies(worker_main_test rtdiff-worker)
