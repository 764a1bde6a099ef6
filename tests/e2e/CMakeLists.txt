# End-to-end tests with real processes: rtdiff, rtdiff-coordinator and rtdiff-worker on loopback.
rtdiff_cc_test(NAME service_e2e_test SRCS service_e2e_test.cc
  DEPS rtdiff_client rtdiff_synthesis rtdiff_test_support TIMEOUT 900)
add_dependencies(service_e2e_test rtdiff rtdiff-coordinator rtdiff-worker)
