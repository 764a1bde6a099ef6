rtdiff_cc_library(NAME rtdiff_cli
  SRCS cli_support.cc dataset_commands.cc env_commands.cc train_command.cc model_commands.cc
       bench_commands.cc synthesize_command.cc illustrate_command.cc analyze_command.cc
       python_plot.cc agent_commands.cc
  PUBLIC_DEPS CLI11::CLI11 absl::status
  DEPS rtdiff_data rtdiff_env rtdiff_diffusion rtdiff_checkpoint rtdiff_compute rtdiff_bench
       rtdiff_service_bench rtdiff_agent_bench rtdiff_agent_training rtdiff_synthesis rtdiff_ood rtdiff_danger_strip rtdiff_analysis rtdiff_client
       nlohmann_json::nlohmann_json absl::strings absl::str_format)

rtdiff_cc_binary(NAME rtdiff OUTPUT_NAME rtdiff
  SRCS rtdiff_main.cc
  DEPS rtdiff_cli)

# `rtdiff analyze --plot` and `rtdiff agent train --plot` run these with /usr/bin/python3; the binary looks for it at
# <bin>/../share/rtdiff/ (override: RTDIFF_PLOT_SCRIPT).
configure_file(plot_trajectories.py ${PROJECT_BINARY_DIR}/share/rtdiff/plot_trajectories.py COPYONLY)
configure_file(plot_learning_curve.py ${PROJECT_BINARY_DIR}/share/rtdiff/plot_learning_curve.py COPYONLY)

# Engine ↔ wire conversions and the absl ↔ gRPC status edge, shared by coordinator, workers and
# the client library.
rtdiff_cc_library(NAME rtdiff_wire
  SRCS wire_format.cc
  PUBLIC_DEPS rtdiff_proto rtdiff_synthesis_options gRPC::grpc++ absl::status)

# The C++ client library of rtdiff.v1.SynthesisService.
rtdiff_cc_library(NAME rtdiff_client
  SRCS synthesis_client.cc
  PUBLIC_DEPS rtdiff_synthesis_options
  DEPS rtdiff_wire)

# The offline RL agents (TD3+BC, IQL) on LibTorch and their replay (torch-free headers, except
# the internal agent_networks.h / agent_losses.h).
rtdiff_cc_library(NAME rtdiff_agent
  SRCS offline_agent.cc agent_networks.cc agent_losses.cc td3_bc_agent.cc iql_agent.cc
       replay_buffer.cc
  PUBLIC_DEPS rtdiff_synthesis absl::statusor
  DEPS ${TORCH_LIBRARIES} absl::strings)

# One offline RL run: data + synthetic source (file or live stream) → agent → Maze2D evaluation.
rtdiff_cc_library(NAME rtdiff_agent_training
  SRCS agent_training.cc
  PUBLIC_DEPS rtdiff_agent absl::statusor
  DEPS rtdiff_client rtdiff_data rtdiff_env nlohmann_json::nlohmann_json absl::strings absl::str_format)
