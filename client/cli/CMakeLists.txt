# The `rtdiff` command line: every subcommand, the flags named at this edge only.
rtdiff_cc_library(NAME rtdiff_cli
  SRCS cli_support.cc dataset_commands.cc env_commands.cc train_command.cc model_commands.cc
       bench_commands.cc bench_service_command.cc synthesize_command.cc illustrate_command.cc analyze_command.cc
       python_plot.cc agent_commands.cc minari_output.cc synthesis_flags.cc
  PUBLIC_DEPS CLI11::CLI11 absl::status
  DEPS rtdiff::base rtdiff::env_spec rtdiff::model rtdiff::synthesis_options rtdiff::wire rtdiff::hdf5 rtdiff::npz rtdiff::dataset_files rtdiff::env rtdiff::diffusion rtdiff::checkpoint rtdiff::runtime rtdiff::bench
       rtdiff::service_bench rtdiff::agent_bench rtdiff::dataset_read_bench rtdiff::agent_training rtdiff::synthesis rtdiff::ood
       rtdiff::analysis rtdiff::client
       nlohmann_json::nlohmann_json absl::strings absl::str_format)

rtdiff_cc_binary(NAME rtdiff OUTPUT_NAME rtdiff
  SRCS rtdiff_main.cc
  DEPS rtdiff::cli)

# `rtdiff analyze --plot` and `rtdiff agent train --plot` run these with /usr/bin/python3; the binary looks for it at
# <bin>/../share/rtdiff/ (override: RTDIFF_PLOT_SCRIPT).
configure_file(plot_trajectories.py ${PROJECT_BINARY_DIR}/share/rtdiff/plot_trajectories.py COPYONLY)
configure_file(plot_learning_curve.py ${PROJECT_BINARY_DIR}/share/rtdiff/plot_learning_curve.py COPYONLY)
install(FILES plot_trajectories.py plot_learning_curve.py DESTINATION share/rtdiff)
