rtdiff_cc_test(NAME checkpoint_test SRCS checkpoint_test.cc DEPS rtdiff::checkpoint LABELS fast)
