rtdiff_cc_test(NAME kmeans_test SRCS kmeans_test.cc DEPS rtdiff::ood LABELS fast)
rtdiff_cc_test(NAME length_control_test SRCS length_control_test.cc DEPS rtdiff::ood LABELS fast)
rtdiff_cc_test(NAME ood_detector_test SRCS ood_detector_test.cc DEPS rtdiff::ood rtdiff::env ${TORCH_LIBRARIES}
  LABELS slow TIMEOUT 600)
rtdiff_cc_test(NAME state_features_test SRCS state_features_test.cc DEPS rtdiff::ood LABELS fast)
