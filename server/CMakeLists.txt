# rtdiff-coordinator (design §3): model repository, worker registry, job scheduling with retries
# and in-order exact-N delivery, the SynthesisService and WorkerGateway on gRPC's callback API,
# health, reflection and Prometheus metrics.

# GLOBAL: targets outside this directory (tests/server) link it through rtdiff_server.
find_package(prometheus-cpp CONFIG REQUIRED GLOBAL)

rtdiff_cc_library(NAME rtdiff_server
  SRCS model_repository.cc job_scheduler.cc worker_registry.cc synthesis_request.cc
       synthesis_service.cc worker_gateway.cc metrics.cc
       listen_address.cc coordinator.cc
  PUBLIC_DEPS rtdiff_wire rtdiff_checkpoint_manifest rtdiff_proto gRPC::grpc++ absl::status
              absl::statusor absl::synchronization absl::time
  DEPS rtdiff_env_spec rtdiff_synthesis_options prometheus-cpp::core prometheus-cpp::pull spdlog::spdlog
       gRPC::grpc++_reflection nlohmann_json::nlohmann_json absl::strings absl::str_format)
target_compile_definitions(rtdiff_server PRIVATE RTDIFF_VERSION="${PROJECT_VERSION}")

rtdiff_cc_binary(NAME rtdiff-coordinator OUTPUT_NAME rtdiff-coordinator
  SRCS coordinator_main.cc
  DEPS rtdiff_server spdlog::spdlog CLI11::CLI11 gRPC::grpc++)
