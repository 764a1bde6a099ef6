rtdiff_cc_test(NAME trajectory_windows_test SRCS trajectory_windows_test.cc DEPS rtdiff::model LABELS fast)
rtdiff_cc_test(NAME window_encoding_test SRCS window_encoding_test.cc DEPS rtdiff::model rtdiff::env LABELS fast)
rtdiff_cc_test(NAME diffusion_config_test SRCS diffusion_config_test.cc DEPS rtdiff::model LABELS fast)
rtdiff_cc_test(NAME normalizer_test SRCS normalizer_test.cc DEPS rtdiff::model LABELS fast)
