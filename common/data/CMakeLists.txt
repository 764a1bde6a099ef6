# Datasets and transition batches (no HDF5: the coordinator links this part), then their files:
# D4RL-layout HDF5 datasets, Minari dataset directories and synthetic transition files.
rtdiff_cc_library(NAME rtdiff_data
  SRCS dataset.cc transition_batch.cc
  PUBLIC_DEPS absl::status
  DEPS absl::strings)

rtdiff_cc_library(NAME rtdiff_hdf5
  SRCS hdf5_support.cc d4rl_hdf5.cc d4rl_hdf5_writer.cc minari_dataset.cc
       minari_dataset_writer.cc minari_metadata.cc synthetic_file.cc
  PUBLIC_DEPS rtdiff::data
  DEPS rtdiff::base hdf5::hdf5_cpp hdf5::hdf5)

# SynthER's .npz layout (numpy zip archives of .npy arrays): no HDF5, zlib for deflated entries.
rtdiff_cc_library(NAME rtdiff_npz
  SRCS npz_file.cc
  PUBLIC_DEPS rtdiff::data
  DEPS rtdiff::base ZLIB::ZLIB)

# Any dataset file by its path: D4RL HDF5, Minari directories (or ids) and .npz.
rtdiff_cc_library(NAME rtdiff_dataset_files
  SRCS dataset_file.cc
  PUBLIC_DEPS rtdiff::data rtdiff::hdf5
  DEPS rtdiff::base rtdiff::npz)
