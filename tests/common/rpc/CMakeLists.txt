rtdiff_cc_test(NAME job_assignment_test SRCS job_assignment_test.cc DEPS rtdiff::wire rtdiff::job_contract LABELS fast)
rtdiff_cc_test(NAME wire_format_test SRCS wire_format_test.cc DEPS rtdiff::wire LABELS fast)
rtdiff_cc_test(NAME job_messages_test SRCS job_messages_test.cc DEPS rtdiff::wire LABELS fast)
