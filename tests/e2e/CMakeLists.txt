# End-to-end tests with real processes: rtdiff, rtdiff-coordinator and rtdiff-worker on loopback.
rtdiff_cc_test(NAME service_e2e_test SRCS service_e2e_test.cc
  DEPS rtdiff::client rtdiff::synthesis rtdiff::hdf5 rtdiff::test_support LABELS slow e2e TIMEOUT 1200
  ONE_PROCESS)
add_dependencies(service_e2e_test rtdiff rtdiff-coordinator rtdiff-worker)
target_compile_definitions(service_e2e_test PRIVATE
  RTDIFF_CLI_BINARY="$<TARGET_FILE:rtdiff>"
  RTDIFF_COORDINATOR_BINARY="$<TARGET_FILE:rtdiff-coordinator>"
  RTDIFF_WORKER_BINARY="$<TARGET_FILE:rtdiff-worker>")

# mTLS, worker identities, the health-only port and certificate rotation (docs/security.md).
rtdiff_cc_test(NAME transport_security_test SRCS transport_security_test.cc
  DEPS rtdiff::client rtdiff::proto rtdiff::runtime rtdiff::checkpoint_fixture rtdiff::scratch_dir
       rtdiff::test_support gRPC::grpc++
  LABELS slow e2e TIMEOUT 300)
add_dependencies(transport_security_test rtdiff rtdiff-coordinator rtdiff-worker)
target_compile_definitions(transport_security_test PRIVATE
  RTDIFF_CLI_BINARY="$<TARGET_FILE:rtdiff>"
  RTDIFF_COORDINATOR_BINARY="$<TARGET_FILE:rtdiff-coordinator>"
  RTDIFF_WORKER_BINARY="$<TARGET_FILE:rtdiff-worker>")

# Per-client connection limits (deploy/connlimit.sh, netfilter connlimit) in a network namespace.
add_test(NAME ConnectionLimitPerClient
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/connlimit_test.sh $<TARGET_FILE:rtdiff-coordinator>)
set_tests_properties(ConnectionLimitPerClient PROPERTIES LABELS "e2e" SKIP_RETURN_CODE 77
  TIMEOUT 120)
