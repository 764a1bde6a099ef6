rtdiff_cc_test(NAME metrics_http_server_test SRCS metrics_http_server_test.cc DEPS rtdiff::metrics_http rtdiff::runtime LABELS fast)
