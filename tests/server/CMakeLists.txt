# Coordinator tests: repository, scheduler, registry and validation with direct calls (no gRPC);
# coordinator_test runs the whole coordinator in-process on a loopback port.
rtdiff_cc_test(NAME model_repository_test SRCS model_repository_test.cc
  DEPS rtdiff::server rtdiff::checkpoint_fixture rtdiff::scratch_dir spdlog::spdlog LABELS fast)
rtdiff_cc_test(NAME job_scheduler_test SRCS job_scheduler_test.cc DEPS rtdiff::server LABELS fast)
rtdiff_cc_test(NAME worker_registry_test SRCS worker_registry_test.cc DEPS rtdiff::server LABELS fast)
rtdiff_cc_test(NAME synthesis_request_test SRCS synthesis_request_test.cc DEPS rtdiff::server LABELS fast)
rtdiff_cc_test(NAME auth_tokens_test SRCS auth_tokens_test.cc
  DEPS rtdiff::server rtdiff::scratch_dir LABELS fast)
rtdiff_cc_test(NAME access_policy_test SRCS access_policy_test.cc
  DEPS rtdiff::server rtdiff::scratch_dir LABELS fast)
rtdiff_cc_test(NAME coordinator_test SRCS coordinator_test.cc
  DEPS rtdiff::server rtdiff::synthesis rtdiff::checkpoint_fixture rtdiff::scratch_dir rtdiff::test_support LABELS slow TIMEOUT 300)

# The coordinator's dynamic section has no LibTorch, HDF5 or MuJoCo (it links the torch-free
# manifest, options and batch layers only).
add_test(NAME CoordinatorLinksNoTorch
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/coordinator_links_no_torch.sh $<TARGET_FILE:rtdiff-coordinator>)
set_tests_properties(CoordinatorLinksNoTorch PROPERTIES LABELS fast)
