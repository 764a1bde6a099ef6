// rtdiff-coordinator: serves rtdiff.v1.SynthesisService to trainers and rtdiff.v1.WorkerGateway to
// workers (docs/architecture.md). Prints "rtdiff-coordinator listening on HOST:PORT" (the bound
// port, also when 0 was asked for) and, with --metrics-listen, "metrics on HOST:PORT" (with
// --health-listen "health on HOST:PORT"; without TLS a line saying so) on stdout once ready; logs
// go to stderr. SIGTERM drains it (health NOT_SERVING, new requests refused, running ones given
// --drain-seconds to finish), then shuts it down; SIGINT shuts it down at once. Exit codes: 0 after
// a clean shutdown, 2 for usage errors, 1 for failures (port in use, repository unreadable).
#include <grpc/support/log.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdio>
#include <string>
#include <thread>

#include "common/base/host_port.h"
#include "common/rpc/transport_flags.h"
#include "server/coordinator.h"

namespace {

constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

// gRPC's own log lines go through spdlog. Until the server is up they are debug-level detail
// (e.g. the bind failure that Start() reports in one line of its own).
std::atomic<bool> g_grpc_started{false};

void GrpcLog(gpr_log_func_args* args) {
  switch (args->severity) {
    case GPR_LOG_SEVERITY_ERROR:
      if (g_grpc_started.load()) {
        spdlog::warn("grpc: {}", args->message);
      } else {
        spdlog::debug("grpc: {}", args->message);
      }
      break;
    case GPR_LOG_SEVERITY_INFO:
      spdlog::debug("grpc: {}", args->message);
      break;
    case GPR_LOG_SEVERITY_DEBUG:
      spdlog::trace("grpc: {}", args->message);
      break;
  }
}

// CLI11's PositiveNumber prints a range up to DBL_MAX; this says what is wrong plainly.
const CLI::Validator kAtLeastOne(
    [](std::string& value) -> std::string {
      try {
        size_t used = 0;
        if (std::stoll(value, &used) >= 1 && used == value.size()) return "";
      } catch (const std::exception&) {
      }
      return "must be an integer >= 1, got " + value;
    },
    "INT>=1");

int Fail(int code, const std::string& message) {
  std::fprintf(stderr, "rtdiff-coordinator: %s\n", message.c_str());
  return code;
}

// Every flag of rtdiff-coordinator, into `options` and the two settings main keeps.
void AddFlags(CLI::App& app, rtdiff::server::CoordinatorOptions* options_out,
              int64_t* drain_seconds_out, std::string* log_level_out) {
  rtdiff::server::CoordinatorOptions& options = *options_out;
  int64_t& drain_seconds = *drain_seconds_out;
  std::string& log_level = *log_level_out;
  app.add_option("--listen", options.listen, "gRPC address HOST:PORT (port 0: any free port)")
      ->required();
  app.add_option("--model-repo", options.model_repo,
                 "Model repository: checkpoints in DIR/<name>/<version>/")
      ->required();
  app.add_option("--metrics-listen", options.metrics_listen,
                 "Serve Prometheus metrics at http://HOST:PORT/metrics");
  app.add_option("--health-listen", options.health_listen,
                 "Plaintext HOST:PORT carrying only grpc.health.v1 (for probes)");
  rtdiff::AddTransportFlags(app, options.transport, "worker and client");
  app.add_option("--auth-tokens", options.auth_tokens,
                 "Clients' bearer tokens, one per line: NAME TOKEN models=A,B|* quota=N "
                 "(docs/security.md); re-read on change");
  app.add_option("--worker-identity-prefix", options.worker_identity_prefix,
                 "With TLS: the SPIFFE ID path that makes a certificate a worker's")
      ->capture_default_str();
  app.add_option("--max-requests", options.max_requests,
                 "Synthesize requests at once; more get RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(kAtLeastOne);
  app.add_option("--request-buffer-mb", options.request_buffer_mb,
                 "MiB of job output one request may hold or reserve for its running jobs (it "
                 "runs as many jobs at once as fit and as there are free slots)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 20));
  app.add_option("--buffer-mb", options.buffer_mb,
                 "MiB of job output all requests together may hold or reserve (a request holding "
                 "nothing may always start one job)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 20));
  app.add_option("--max-attempts", options.max_attempts,
                 "Attempts per job before the request fails with ABORTED")
      ->capture_default_str()
      ->check(kAtLeastOne);
  app.add_option("--job-lease-seconds", options.job_lease_seconds,
                 "A job whose progress (reported in worker heartbeats) stalls this long is "
                 "cancelled and re-run on another worker")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{86400}));
  app.add_option("--drain-seconds", drain_seconds,
                 "On SIGTERM: how long running requests may take to finish before they are ended "
                 "with UNAVAILABLE (clients resume them); 0 = at once. SIGINT does not wait")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{3600}));
  app.add_option("--heartbeat-ms", options.heartbeat_ms,
                 "Worker heartbeat interval; workers silent for 3 intervals are dropped")
      ->capture_default_str()
      ->check(kAtLeastOne);
  app.add_option("--max-streams-per-connection", options.max_streams_per_connection,
                 "Calls one HTTP/2 connection may have open at once")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{1000}));
  app.add_option("--grpc-memory-mb", options.grpc_memory_mb,
                 "MiB gRPC's buffers may use for all connections together")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{16}, int64_t{1} << 20));
  app.add_option("--new-worker-slots", options.new_worker_slots,
                 "Slots a newly registered worker may fill before its first good result (one "
                 "more per good result); 0 = all it claims at once")
      ->capture_default_str()
      ->check(CLI::Range(0, 256));
  app.add_flag("--reflection", options.reflection,
               "Serve gRPC server reflection on --listen (to callers SynthesisService admits)");
  app.add_option("--log-level", log_level, "trace, debug, info, warn or error")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
}

// Parses and checks the flags; returns -1 to go on, else the exit code.
int ParseFlags(int argc, char** argv, rtdiff::server::CoordinatorOptions* options_out,
               int64_t* drain_seconds_out, std::string* log_level_out) {
  rtdiff::server::CoordinatorOptions& options = *options_out;
  CLI::App app{"rtdiff-coordinator: RTDiff synthesis service (coordinator)"};
  AddFlags(app, options_out, drain_seconds_out, log_level_out);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return Fail(kExitUsage, std::string(e.what()) + " (see --help)");
  }
  for (const auto& [flag, value] : {std::pair{"--listen", options.listen},
                                    std::pair{"--metrics-listen", options.metrics_listen},
                                    std::pair{"--health-listen", options.health_listen}}) {
    if (value.empty() && std::string(flag) != "--listen") continue;
    if (absl::Status s = rtdiff::ValidateHostPort(value, flag); !s.ok()) {
      return Fail(kExitUsage, std::string(s.message()));
    }
  }
  if (absl::Status s = rtdiff::ValidateTransport(options.transport, options.listen, "--listen");
      !s.ok()) {
    return Fail(kExitUsage, std::string(s.message()));
  }
  return -1;
}

// The lines scripts and tests wait for: the bound ports, and what is not protected.
void PrintListening(const rtdiff::server::Coordinator& coordinator,
                    const rtdiff::server::CoordinatorOptions& options) {
  const std::string host = rtdiff::ParseHostPort(options.listen, "--listen")->host;
  std::printf("rtdiff-coordinator listening on %s:%d\n", host.c_str(), coordinator.port());
  if (!options.metrics_listen.empty()) {
    const std::string metrics_host =
        rtdiff::ParseHostPort(options.metrics_listen, "--metrics-listen")->host;
    std::printf("metrics on %s:%d\n", metrics_host.c_str(), coordinator.metrics_port());
  }
  if (!options.health_listen.empty()) {
    const std::string health_host =
        rtdiff::ParseHostPort(options.health_listen, "--health-listen")->host;
    std::printf("health on %s:%d\n", health_host.c_str(), coordinator.health_port());
  }
  if (options.auth_tokens.empty()) {
    std::printf("no --auth-tokens: any client that reaches the port may synthesize\n");
  }
  if (!options.transport.tls()) {
    std::printf("plaintext gRPC%s: no TLS, no worker identities\n",
                options.transport.insecure ? " (--insecure)" : " on loopback");
  }
  std::fflush(stdout);
}

// Until SIGINT or SIGTERM (blocked in every thread, taken here): SIGTERM drains for up to
// `drain_seconds`, a second signal ends the drain.
void WaitForStop(rtdiff::server::Coordinator& coordinator, const sigset_t& signals,
                 int64_t drain_seconds) {
  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("received {}", signal_number == SIGINT ? "SIGINT" : "SIGTERM");
  if (signal_number == SIGTERM && drain_seconds > 0) {
    // Let running requests finish; a second signal ends the wait.
    std::atomic<bool> drained{false};
    std::thread drain([&] {
      coordinator.Drain(absl::Seconds(drain_seconds));
      drained = true;
    });
    const timespec poll = {0, 100 * 1000 * 1000};
    while (!drained.load()) {
      if (sigtimedwait(&signals, nullptr, &poll) > 0) {
        spdlog::warn("second stop signal: ending the drain now");
        coordinator.AbortDrain();
      }
    }
    drain.join();
  }
}

}  // namespace

int main(int argc, char** argv) {
  rtdiff::server::CoordinatorOptions options;
  int64_t drain_seconds = 20;
  std::string log_level = "info";
  if (const int code = ParseFlags(argc, argv, &options, &drain_seconds, &log_level); code >= 0) {
    return code;
  }
  // Signals are taken by sigwait below; every thread started from here on inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto logger = spdlog::stderr_color_mt("rtdiff-coordinator");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(log_level));
  spdlog::set_pattern("%Y-%m-%d %H:%M:%S.%e %^%l%$ %v");
  gpr_set_log_function(GrpcLog);

  absl::StatusOr<std::unique_ptr<rtdiff::server::Coordinator>> coordinator =
      rtdiff::server::Coordinator::Start(options);
  if (!coordinator.ok()) return Fail(kExitFailure, std::string(coordinator.status().message()));
  g_grpc_started.store(true);
  PrintListening(**coordinator, options);
  WaitForStop(**coordinator, signals, drain_seconds);
  (*coordinator)->Shutdown(absl::Seconds(5));
  coordinator->reset();
  return 0;
}
