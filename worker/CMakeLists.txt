# rtdiff-worker: dials the coordinator, caches checkpoints by digest, runs synthesis jobs.
if(NOT TARGET prometheus-cpp::core)
  find_package(prometheus-cpp CONFIG REQUIRED)
endif()

# Metrics use prometheus-cpp's registry and text format (core) but not its civetweb Exposer
# (pull), whose 100 KiB thread stacks cannot hold LibTorch's static TLS: see
# common/metrics_http_server.h.

rtdiff_cc_library(NAME rtdiff_worker_lib
  SRCS worker_metrics.cc job_runner.cc job_messages.cc checkpoint_cache.cc
       coordinator_session.cc health_server.cc
  PUBLIC_DEPS rtdiff_synthesis rtdiff_proto rtdiff_wire gRPC::grpc++ absl::status absl::statusor
              absl::synchronization absl::flat_hash_map absl::flat_hash_set absl::time
  DEPS rtdiff_checkpoint rtdiff_metrics_http prometheus-cpp::core gRPC::grpc++_reflection spdlog::spdlog absl::strings
       absl::str_format)

rtdiff_cc_binary(NAME rtdiff-worker OUTPUT_NAME rtdiff-worker
  SRCS worker_main.cc
  DEPS rtdiff_worker_lib rtdiff_compute rtdiff_base spdlog::spdlog CLI11::CLI11 absl::strings absl::str_format)
target_compile_definitions(rtdiff-worker PRIVATE RTDIFF_VERSION="${PROJECT_VERSION}")
