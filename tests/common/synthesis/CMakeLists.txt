rtdiff_cc_test(NAME synthesizer_test SRCS synthesizer_test.cc DEPS rtdiff::synthesis LABELS fast)
rtdiff_cc_test(NAME synthesis_options_test SRCS synthesis_options_test.cc DEPS rtdiff::synthesis_options LABELS fast)
rtdiff_cc_test(NAME job_contract_test SRCS job_contract_test.cc DEPS rtdiff::job_contract rtdiff::base LABELS fast)
