rtdiff_cc_test(NAME offline_agent_test SRCS offline_agent_test.cc DEPS rtdiff::agent rtdiff::runtime ${TORCH_LIBRARIES} LABELS fast)
rtdiff_cc_test(NAME agent_losses_test SRCS agent_losses_test.cc DEPS rtdiff::agent ${TORCH_LIBRARIES} LABELS fast)
rtdiff_cc_test(NAME replay_buffer_test SRCS replay_buffer_test.cc DEPS rtdiff::agent LABELS fast)
rtdiff_cc_test(NAME sac_agent_test SRCS sac_agent_test.cc DEPS rtdiff::scratch_dir rtdiff::agent rtdiff::runtime LABELS fast)
rtdiff_cc_test(NAME locomotion_datasets_test SRCS locomotion_datasets_test.cc
  DEPS rtdiff::scratch_dir rtdiff::agent_training rtdiff::hdf5 rtdiff::env rtdiff::runtime LABELS slow ONE_PROCESS)
