rtdiff_cc_test(NAME checkpoint_test SRCS checkpoint_test.cc DEPS rtdiff::scratch_dir rtdiff::checkpoint rtdiff::model_fixtures LABELS fast)
