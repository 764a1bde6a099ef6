rtdiff_cc_test(NAME synthesis_analysis_test SRCS synthesis_analysis_test.cc DEPS rtdiff::analysis LABELS fast)
rtdiff_cc_test(NAME simulator_correction_test SRCS simulator_correction_test.cc DEPS rtdiff::analysis LABELS fast)
