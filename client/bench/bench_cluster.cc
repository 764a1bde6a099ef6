#include "client/bench/bench_cluster.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <regex>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/checkpoint/checkpoint.h"

namespace rtdiff {
namespace {

using std::chrono::seconds;

// The body of GET `path` from 127.0.0.1:`port` ("" on any error).
std::string HttpGetLocal(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  const std::string request = absl::StrCat("GET ", path, " HTTP/1.0\r\n\r\n");
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      ::write(fd, request.data(), request.size()) == static_cast<ssize_t>(request.size())) {
    char buffer[4096];
    for (ssize_t n; (n = ::read(fd, buffer, sizeof(buffer))) > 0;) response.append(buffer, n);
  }
  ::close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

}  // namespace

absl::Status WriteUntrainedCheckpoint(const std::string& dir, int64_t width, int64_t depth,
                                      int64_t time_dim, uint64_t seed) {
  ModelSpec spec;
  spec.env_name = "maze2d-umaze";
  spec.layout = {Direction::kReverse, 4, 2, 32};
  spec.net.width = width;
  spec.net.depth = depth;
  spec.net.time_dim = time_dim > 0 ? time_dim : DefaultTimeDim(spec.layout);
  NormalizerStats stats;
  stats.obs_mean = {2.0f, 2.0f, 0.0f, 0.0f};
  stats.obs_std = {1.0f, 1.0f, 2.0f, 2.0f};
  stats.action_mean = {0.0f, 0.0f};
  stats.action_std = {0.7f, 0.7f};
  stats.delta_mean = {0.0f, 0.0f, 0.0f, 0.0f};
  stats.delta_std = {0.03f, 0.03f, 0.2f, 0.2f};
  stats.reward_std = 0.3f;
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<DiffusionModel> model,
                          DiffusionModel::Create(spec, stats, seed));
  StatePool pool;
  pool.states = FloatMatrix(1024, 4);
  Rng rng(seed + 1);
  for (float& v : pool.states.data) v = static_cast<float>(rng.Normal());
  pool.terminal.assign(1024, 0);
  return SaveCheckpoint(dir, *model, TrainSummary{}, pool, /*overwrite=*/false);
}

absl::StatusOr<std::unique_ptr<BenchCluster>> BenchCluster::Start(
    const std::string& bin_dir, const std::string& repo, const std::string& work_dir, int workers,
    int threads, const std::vector<std::string>& flags) {
  const std::string coordinator_bin = bin_dir + "/rtdiff-coordinator";
  const std::string worker_bin = bin_dir + "/rtdiff-worker";
  for (const std::string& bin : {coordinator_bin, worker_bin}) {
    if (::access(bin.c_str(), X_OK) != 0) {
      return absl::FailedPreconditionError(absl::StrCat(bin, ": not found or not executable"));
    }
  }
  auto cluster = std::unique_ptr<BenchCluster>(new BenchCluster());
  std::vector<std::string> args{"--listen", "127.0.0.1:0", "--model-repo", repo};
  args.insert(args.end(), flags.begin(), flags.end());
  cluster->coordinator_ =
      std::make_unique<ChildProcess>(coordinator_bin, args, work_dir + "/coordinator.log");
  const std::string line =
      cluster->coordinator_->ReadLineStartingWith("rtdiff-coordinator listening on", seconds(60));
  std::smatch m;
  if (!std::regex_search(line, m, std::regex(R"((127\.0\.0\.1:\d+))"))) {
    return absl::FailedPreconditionError(
        absl::StrCat("rtdiff-coordinator did not come up: ", cluster->coordinator_->Stderr()));
  }
  cluster->target_ = m[1].str();
  for (int i = 0; i < workers; ++i) {
    auto& w = cluster->workers_.emplace_back(std::make_unique<ChildProcess>(
        worker_bin,
        std::vector<std::string>{"--coordinator", cluster->target_, "--threads",
                                 std::to_string(threads), "--slots", "1", "--cache-dir",
                                 absl::StrCat(work_dir, "/cache-", i), "--worker-id",
                                 absl::StrCat("bench-", i), "--metrics-listen", "127.0.0.1:0"},
        absl::StrCat(work_dir, "/worker-", i, ".log")));
    const std::string metrics = w->ReadLineStartingWith("metrics on", seconds(60));
    const size_t colon = metrics.rfind(':');
    if (colon == std::string::npos ||
        w->ReadLineStartingWith("rtdiff-worker", seconds(60)).find("registered") ==
            std::string::npos) {
      return absl::FailedPreconditionError(
          absl::StrCat("rtdiff-worker ", i, " did not register: ", w->Stderr()));
    }
    cluster->worker_metrics_ports_.push_back(std::atoi(metrics.c_str() + colon + 1));
  }
  return cluster;
}

BenchCluster::~BenchCluster() {
  for (auto& w : workers_) w->Signal(SIGTERM);
  for (auto& w : workers_) w->Wait(seconds(10));
  if (coordinator_ != nullptr) {
    coordinator_->Signal(SIGTERM);
    coordinator_->Wait(seconds(10));
  }
}

std::vector<double> BenchCluster::WorkersSamplingSeconds() const {
  std::vector<double> out;
  for (int port : worker_metrics_ports_) {
    const std::string text = HttpGetLocal(port, "/metrics");
    const std::string key = "\nrtdiff_worker_job_duration_seconds_sum ";
    const size_t at = text.find(key);
    out.push_back(at == std::string::npos ? -1 : std::atof(text.c_str() + at + key.size()));
  }
  return out;
}

}  // namespace rtdiff
