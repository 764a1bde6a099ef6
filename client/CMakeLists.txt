rtdiff_cc_library(NAME rtdiff_cli
  SRCS cli_support.cc dataset_commands.cc env_commands.cc train_command.cc model_commands.cc
       bench_commands.cc synthesize_command.cc illustrate_command.cc analyze_command.cc
  PUBLIC_DEPS CLI11::CLI11 absl::status
  DEPS rtdiff_data rtdiff_env rtdiff_diffusion rtdiff_checkpoint rtdiff_compute rtdiff_bench
       rtdiff_service_bench rtdiff_synthesis rtdiff_ood rtdiff_danger_strip rtdiff_analysis rtdiff_client
       nlohmann_json::nlohmann_json absl::strings absl::str_format)

rtdiff_cc_binary(NAME rtdiff OUTPUT_NAME rtdiff
  SRCS rtdiff_main.cc
  DEPS rtdiff_cli)

# `rtdiff analyze --plot` runs this with /usr/bin/python3; the binary looks for it at
# <bin>/../share/rtdiff/ (override: RTDIFF_PLOT_SCRIPT).
configure_file(plot_trajectories.py ${PROJECT_BINARY_DIR}/share/rtdiff/plot_trajectories.py COPYONLY)

# Engine ↔ wire conversions and the absl ↔ gRPC status edge, shared by coordinator, workers and
# the client library.
rtdiff_cc_library(NAME rtdiff_wire
  SRCS wire_format.cc
  PUBLIC_DEPS rtdiff_proto rtdiff_synthesis gRPC::grpc++ absl::status)

# The C++ client library of rtdiff.v1.SynthesisService.
rtdiff_cc_library(NAME rtdiff_client
  SRCS synthesis_client.cc
  PUBLIC_DEPS rtdiff_synthesis
  DEPS rtdiff_wire)
