# The RL agents (offline TD3+BC and IQL, online SAC) on LibTorch and their replay (torch-free headers, except
# the internal agent_networks.h / agent_losses.h).
rtdiff_cc_library(NAME rtdiff_agent
  SRCS offline_agent.cc agent_networks.cc agent_losses.cc td3_bc_agent.cc iql_agent.cc
       sac_agent.cc replay_buffer.cc
  PUBLIC_DEPS rtdiff::base rtdiff::data absl::statusor
  DEPS ${TORCH_LIBRARIES} absl::strings)

# One offline RL run: data + synthetic source (file or live stream) → agent → evaluation in the
# env; one online SAC run in a locomotion env (the behaviour policies of D4RL's datasets).
rtdiff_cc_library(NAME rtdiff_agent_training
  SRCS agent_training.cc online_training.cc locomotion_datasets.cc
  PUBLIC_DEPS rtdiff::agent rtdiff::data rtdiff::env_spec rtdiff::transport absl::statusor
  DEPS rtdiff::base rtdiff::client rtdiff::hdf5 rtdiff::npz rtdiff::dataset_files rtdiff::env nlohmann_json::nlohmann_json absl::strings absl::str_format)
