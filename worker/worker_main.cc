// rtdiff-worker: dials the coordinator, registers, fetches checkpoints by digest into a local
// cache, runs synthesis jobs on a pool of slots and streams their results back
// (docs/architecture.md).
//
//   rtdiff-worker --coordinator HOST:PORT [--threads T] [--slots K] [--cache-dir DIR]
//                 [--metrics-listen HOST:PORT] [--health-listen HOST:PORT] [--worker-id ID]
//                 [--drain-seconds 30]
//                 [--tls-cert FILE --tls-key FILE --tls-ca FILE | --insecure]
//
// Prints "rtdiff-worker <id> registered with HOST:PORT" on stdout each time it registers; logs go
// to stderr (level from SPDLOG_LEVEL, e.g. SPDLOG_LEVEL=debug). SIGTERM drains it (no new jobs,
// running ones finished within --drain-seconds or handed back, results flushed; exit 0), SIGINT
// stops it at once (its jobs re-run elsewhere; exit 0); a second signal exits at once. Exit 2 on a
// usage error, 1 on any other failure.
#include <fcntl.h>
#include <signal.h>
#include <spdlog/cfg/env.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/base/heap_tuning.h"
#include "common/base/host_port.h"
#include "common/rpc/transport_flags.h"
#include "worker/worker.h"

#ifndef RTDIFF_VERSION
#define RTDIFF_VERSION "unknown"
#endif

namespace {

constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;

int g_signal_pipe[2] = {-1, -1};

extern "C" void OnStopSignal(int signal_number) {
  const char byte = static_cast<char>(signal_number);
  [[maybe_unused]] const ssize_t n = ::write(g_signal_pipe[1], &byte, 1);
}

constexpr char kFallbackCacheDir[] = "/tmp/rtdiff-worker-cache";

// ~/.cache/rtdiff, or kFallbackCacheDir without a HOME.
std::string DefaultCacheDir() {
  const char* home = std::getenv("HOME");
  if (home != nullptr && home[0] != '\0') return absl::StrCat(home, "/.cache/rtdiff");
  return kFallbackCacheDir;
}

std::string DefaultWorkerId() {
  char host[256] = {};
  if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') {
    std::snprintf(host, sizeof(host), "localhost");
  }
  std::random_device device;
  return absl::StrFormat("%s:%d:%06x", host, ::getpid(), device() & 0xffffff);
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "rtdiff-worker: %s\n", message.c_str());
  return kExitFailure;
}

// "HOST" of "HOST:PORT".
std::string Host(const std::string& host_port) { return host_port.substr(0, host_port.rfind(':')); }

int Usage(const std::string& message) {
  std::fprintf(stderr, "rtdiff-worker: %s\n", message.c_str());
  return kExitUsage;
}

// Parses and checks the flags into `options`; returns -1 to go on, else the exit code.
int ParseFlags(int argc, char** argv, rtdiff::WorkerOptions* options, int64_t* drain_seconds) {
  CLI::App app{"rtdiff-worker: runs RTDiff synthesis jobs for an rtdiff coordinator"};
  options->cache_dir = DefaultCacheDir();
  app.add_option("--coordinator", options->coordinator, "Coordinator address HOST:PORT")
      ->required();
  app.add_option("--threads", options->threads,
                 "Compute threads per job (0 = the number of cores); results depend on it")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  app.add_option("--slots", options->slots, "Jobs run at once")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  app.add_option("--drain-seconds", *drain_seconds,
                 "On SIGTERM: how long running jobs may take to finish before they are handed "
                 "back to the coordinator")
      ->check(CLI::Range(int64_t{0}, int64_t{3600}))
      ->capture_default_str();
  app.add_option(
         "--cache-dir", options->cache_dir,
         "Checkpoint cache directory (default ~/.cache/rtdiff, else /tmp/rtdiff-worker-cache)")
      ->capture_default_str();
  app.add_option("--metrics-listen", options->metrics_listen,
                 "Serve Prometheus metrics at GET /metrics on HOST:PORT");
  app.add_option("--health-listen", options->health_listen,
                 "Serve grpc.health.v1 on HOST:PORT (SERVING while registered)");
  app.add_option("--worker-id", options->worker_id,
                 "Worker id (default host:pid:random); with TLS the certificate's SPIFFE ID is the "
                 "id the coordinator uses");
  rtdiff::AddTransportFlags(app, options->transport, "the coordinator's");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return Usage(e.what());
  }
  if (absl::Status s = rtdiff::ValidateHostPort(options->coordinator, "--coordinator", 1);
      !s.ok()) {
    return Usage(std::string(s.message()));
  }
  for (const auto& [flag, value] :
       {std::pair<const char*, const std::string&>{"--metrics-listen", options->metrics_listen},
        std::pair<const char*, const std::string&>{"--health-listen", options->health_listen}}) {
    if (value.empty()) continue;
    if (absl::Status s = rtdiff::ValidateHostPort(value, flag); !s.ok()) {
      return Usage(std::string(s.message()));
    }
  }
  if (absl::Status s =
          rtdiff::ValidateTransport(options->transport, options->coordinator, "--coordinator");
      !s.ok()) {
    return Usage(std::string(s.message()));
  }
  if (options->cache_dir.empty()) return Usage("--cache-dir: must not be empty");
  if (options->worker_id.empty()) options->worker_id = DefaultWorkerId();
  // The default under HOME may be unusable (a read-only home in a container).
  if (app.count("--cache-dir") == 0) options->fallback_cache_dir = kFallbackCacheDir;
  return -1;
}

// Stop signals may land on any thread (OpenBLAS starts its own before main): the handler only
// writes to a pipe, and WatchStopSignals acts on it.
bool InstallStopSignals() {
  if (::pipe(g_signal_pipe) != 0 || ::fcntl(g_signal_pipe[1], F_SETFL, O_NONBLOCK) != 0) {
    return false;
  }
  struct sigaction action = {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
  return true;
}

// Until the pipe's 0 byte: SIGTERM drains the worker, SIGINT stops it, a second signal exits.
void WatchStopSignals(rtdiff::Worker* running, int64_t drain_seconds) {
  int signals = 0;
  char byte = 0;
  std::thread drainer;
  while (::read(g_signal_pipe[0], &byte, 1) == 1 && byte != 0) {
    if (++signals > 1) {
      spdlog::warn("second stop signal: exiting now");
      std::_Exit(kExitFailure);
    }
    if (byte == SIGTERM) {
      spdlog::info("SIGTERM: draining (up to {} s)", drain_seconds);
      drainer =
          std::thread([running, drain_seconds] { running->Drain(absl::Seconds(drain_seconds)); });
    } else {
      spdlog::info("SIGINT: stopping");
      running->Stop();
    }
  }
  if (drainer.joinable()) drainer.join();
}

}  // namespace

int main(int argc, char** argv) {
  // Every job allocates and frees the same few large buffers (noise, sampler state, transitions:
  // tens of MB); keep them in the heap (heap_tuning.h).
  rtdiff::KeepLargeBuffersInHeap();
  rtdiff::WorkerOptions options;
  int64_t drain_seconds = 30;
  if (const int code = ParseFlags(argc, argv, &options, &drain_seconds); code >= 0) return code;
  spdlog::set_default_logger(spdlog::stderr_color_mt("rtdiff-worker"));
  spdlog::cfg::load_env_levels();
  if (!InstallStopSignals()) return Fail("cannot create the signal pipe");

  options.version = RTDIFF_VERSION;
  options.on_registration_change = [&options](bool registered) {
    if (!registered) return;
    std::printf("rtdiff-worker %s registered with %s\n", options.worker_id.c_str(),
                options.coordinator.c_str());
    std::fflush(stdout);
  };
  options.on_listening = [&options](int metrics_port, int health_port) {
    if (metrics_port > 0) {
      std::printf("metrics on %s:%d\n", Host(options.metrics_listen).c_str(), metrics_port);
    }
    if (health_port > 0) {
      std::printf("health on %s:%d\n", Host(options.health_listen).c_str(), health_port);
    }
    std::fflush(stdout);
  };
  absl::StatusOr<std::unique_ptr<rtdiff::Worker>> worker = rtdiff::Worker::Start(options);
  if (!worker.ok()) return Fail(std::string(worker.status().message()));
  rtdiff::Worker* running = worker->get();

  std::thread watcher(WatchStopSignals, running, drain_seconds);
  running->Wait();
  const char done = 0;
  [[maybe_unused]] const ssize_t n = ::write(g_signal_pipe[1], &done, 1);
  watcher.join();
  return 0;
}
