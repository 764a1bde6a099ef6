# rtdiff-coordinator (docs/architecture.md): model repository, worker registry, job scheduling with retries
# and in-order exact-N delivery, the SynthesisService and WorkerGateway on gRPC's callback API,
# health, reflection and Prometheus metrics. Torch-free: tests/server/coordinator_links_no_torch.sh.
rtdiff_cc_library(NAME rtdiff_server
  SRCS model_repository.cc job_scheduler.cc worker_registry.cc synthesis_request.cc
       synthesis_service.cc worker_gateway.cc metrics.cc access_policy.cc auth_tokens.cc
       coordinator.cc call_gate.cc
  PUBLIC_DEPS rtdiff::data rtdiff::job_contract rtdiff::wire rtdiff::transport rtdiff::checkpoint_manifest rtdiff::proto gRPC::grpc++
              absl::status
              absl::statusor absl::synchronization absl::time
  DEPS rtdiff::base rtdiff::env_spec rtdiff::synthesis_options rtdiff::metrics_http prometheus-cpp::core
       spdlog::spdlog gRPC::grpc++_reflection nlohmann_json::nlohmann_json absl::strings
       absl::str_format)
target_compile_definitions(rtdiff_server PRIVATE RTDIFF_VERSION="${PROJECT_VERSION}")

rtdiff_cc_binary(NAME rtdiff-coordinator OUTPUT_NAME rtdiff-coordinator
  SRCS coordinator_main.cc
  DEPS rtdiff::server rtdiff::base rtdiff::wire spdlog::spdlog CLI11::CLI11 gRPC::grpc++)
