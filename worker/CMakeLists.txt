# rtdiff-worker: dials the coordinator, caches checkpoints by digest, runs synthesis jobs.

# Metrics use prometheus-cpp's registry and text format (core) but not its civetweb Exposer,
# whose fixed 100 KiB thread stacks cannot hold LibTorch's static TLS: see
# common/runtime/metrics_http_server.h.
rtdiff_cc_library(NAME rtdiff_worker_lib
  SRCS worker_metrics.cc job_runner.cc checkpoint_cache.cc
       coordinator_session.cc health_server.cc worker.cc
  PUBLIC_DEPS rtdiff::synthesis rtdiff::proto rtdiff::wire rtdiff::transport gRPC::grpc++ absl::status absl::statusor
              absl::synchronization absl::flat_hash_map absl::flat_hash_set absl::time
  DEPS rtdiff::base rtdiff::checkpoint rtdiff::job_contract rtdiff::metrics_http rtdiff::ood rtdiff::runtime rtdiff::synthesis_options prometheus-cpp::core gRPC::grpc++_reflection
       spdlog::spdlog absl::strings absl::str_format)

rtdiff_cc_binary(NAME rtdiff-worker OUTPUT_NAME rtdiff-worker
  SRCS worker_main.cc
  DEPS rtdiff::worker_lib rtdiff::wire rtdiff::base spdlog::spdlog CLI11::CLI11 absl::strings
       absl::str_format)
target_compile_definitions(rtdiff-worker PRIVATE RTDIFF_VERSION="${PROJECT_VERSION}")
