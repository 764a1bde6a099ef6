rtdiff_cc_test(NAME noise_control_test SRCS noise_control_test.cc DEPS rtdiff::diffusion rtdiff::ks_pvalue LABELS fast)
rtdiff_cc_test(NAME edm_test SRCS edm_test.cc DEPS rtdiff::diffusion LABELS fast)
rtdiff_cc_test(NAME denoiser_test SRCS denoiser_test.cc DEPS rtdiff::diffusion LABELS fast)
rtdiff_cc_test(NAME diffusion_learning_test SRCS diffusion_learning_test.cc DEPS rtdiff::diffusion
  LABELS slow TIMEOUT 900 ONE_PROCESS)
rtdiff_cc_test(NAME diffusion_model_test SRCS diffusion_model_test.cc DEPS rtdiff::scratch_dir rtdiff::diffusion rtdiff::model_fixtures LABELS fast)
rtdiff_cc_test(NAME trainer_test SRCS trainer_test.cc DEPS rtdiff::diffusion LABELS fast)
