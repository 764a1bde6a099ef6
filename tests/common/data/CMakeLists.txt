rtdiff_cc_test(NAME d4rl_hdf5_test SRCS d4rl_hdf5_test.cc DEPS rtdiff::hdf5 hdf5::hdf5_cpp hdf5::hdf5 LABELS fast)
rtdiff_cc_test(NAME npz_file_test SRCS npz_file_test.cc DEPS rtdiff::npz LABELS fast)
rtdiff_cc_test(NAME minari_dataset_test SRCS minari_dataset_test.cc DEPS rtdiff::scratch_dir rtdiff::dataset_files rtdiff::npz LABELS fast)
