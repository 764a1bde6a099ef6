# Tests of the `rtdiff` binary, run as a child process (tests/support/cli_runner.h finds it through
# $<TARGET_FILE:rtdiff>).
rtdiff_cc_test(NAME cli_test SRCS cli_test.cc DEPS rtdiff::hdf5 rtdiff::cli_runner rtdiff::scratch_dir nlohmann_json::nlohmann_json LABELS slow)
rtdiff_cc_test(NAME model_cli_test SRCS model_cli_test.cc DEPS rtdiff::checkpoint_fixture rtdiff::cli_runner rtdiff::scratch_dir nlohmann_json::nlohmann_json LABELS slow)
rtdiff_cc_test(NAME analyze_cli_test SRCS analyze_cli_test.cc DEPS rtdiff::synthesis rtdiff::hdf5 rtdiff::npz rtdiff::cli_runner rtdiff::scratch_dir nlohmann_json::nlohmann_json LABELS slow TIMEOUT 900 ONE_PROCESS)
rtdiff_cc_test(NAME agent_cli_test SRCS agent_cli_test.cc DEPS rtdiff::hdf5 rtdiff::test_support rtdiff::cli_runner rtdiff::scratch_dir nlohmann_json::nlohmann_json LABELS slow TIMEOUT 600)
rtdiff_cc_test(NAME dataset_cli_test SRCS dataset_cli_test.cc DEPS rtdiff::hdf5 rtdiff::dataset_files rtdiff::cli_runner rtdiff::scratch_dir nlohmann_json::nlohmann_json LABELS slow TIMEOUT 300)
foreach(t cli_test model_cli_test analyze_cli_test agent_cli_test dataset_cli_test)
  add_dependencies(${t} rtdiff)
endforeach()
rtdiff_cc_test(NAME cli_support_test SRCS cli_support_test.cc DEPS rtdiff::cli LABELS fast)
