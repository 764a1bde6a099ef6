# Benchmarks: measurement tools behind `rtdiff bench …`, reporting ratios measured in one run.
# Above the engine and the client library, below the command line (client/cli).
rtdiff_cc_library(NAME rtdiff_bench
  SRCS sampler_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff::base rtdiff::diffusion rtdiff::runtime absl::strings)

rtdiff_cc_library(NAME rtdiff_service_bench
  SRCS service_benchmark.cc bench_cluster.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff::base rtdiff::client rtdiff::synthesis rtdiff::checkpoint rtdiff::runtime absl::strings
       nlohmann_json::nlohmann_json)

rtdiff_cc_library(NAME rtdiff_agent_bench
  SRCS agent_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff::base rtdiff::agent rtdiff::runtime absl::strings)

# `rtdiff bench service --python DIR` runs this with /usr/bin/python3 from <bin>/../share/rtdiff/.
configure_file(python_stream.py ${PROJECT_BINARY_DIR}/share/rtdiff/python_stream.py COPYONLY)

rtdiff_cc_library(NAME rtdiff_dataset_read_bench
  SRCS dataset_read_benchmark.cc
  PUBLIC_DEPS absl::statusor
  DEPS rtdiff::base rtdiff::dataset_files absl::strings)
