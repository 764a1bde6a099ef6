// The rtdiff-worker binary against the in-process fake coordinator: flags, the registration line,
// health and metrics endpoints, and a clean stop on SIGTERM.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include "common/runtime/child_process.h"
#include "tests/support/probes.h"
#include "tests/support/scratch_dir.h"
#include "tests/worker/fake_coordinator.h"
#include "worker/coordinator_session.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using testing::FakeCoordinator;
using testing::FakeServer;
using testing::HealthStatus;
using testing::HttpGet;
using testing::kNotServing;
using testing::kServing;
using testing::WaitFor;

const std::string kWorker = RTDIFF_WORKER_BINARY;

// rtdiff-worker with `args`, its stderr in `stderr_path`.
class WorkerProcess : public ChildProcess {
 public:
  WorkerProcess(const std::vector<std::string>& args, const std::string& stderr_path)
      : ChildProcess(kWorker, args, stderr_path) {}
};

class WorkerMainTest : public ::testing::Test {
 protected:
  void SetUp() override { root_ = scratch_.path(); }
  testing::ScratchDir scratch_{"worker_main_test"};  // first: outlives what uses its files
  fs::path root_;
};

TEST_F(WorkerMainTest, UsageErrorsExitTwoWithOneLineNamingTheFlag) {
  struct Case {
    std::vector<std::string> args;
    std::string flag;
  };
  for (const Case& c :
       std::vector<Case>{{{}, "--coordinator"},
                         {{"--coordinator", "no-port"}, "--coordinator"},
                         {{"--coordinator", "h:1", "--slots", "0"}, "--slots"},
                         {{"--coordinator", "h:1", "--threads", "-1"}, "--threads"},
                         {{"--coordinator", "h:1", "--metrics-listen", "x"}, "--metrics-listen"},
                         {{"--coordinator", "h:1", "--health-listen", "x:y"}, "--health-listen"},
                         {{"--coordinator", "h:1", "--no-such-flag"}, "--no-such-flag"}}) {
    WorkerProcess worker(c.args, (root_ / "stderr.txt").string());
    EXPECT_EQ(worker.Wait(std::chrono::seconds(30)), 2) << c.flag;
    const std::string text = worker.Stderr();
    EXPECT_NE(text.find(c.flag), std::string::npos) << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  }
}

TEST_F(WorkerMainTest, StartupFailuresExitOneNamingTheFlag) {
  std::ofstream(root_ / "a-file") << "x";
  WorkerProcess bad_cache({"--coordinator", "127.0.0.1:1", "--threads", "1", "--cache-dir",
                           (root_ / "a-file" / "cache").string()},
                          (root_ / "stderr-cache.txt").string());
  EXPECT_EQ(bad_cache.Wait(std::chrono::seconds(30)), 1);
  EXPECT_NE(bad_cache.Stderr().find("--cache-dir"), std::string::npos) << bad_cache.Stderr();

  // A health port another worker holds is refused, not shared (gRPC's SO_REUSEPORT is off).
  WorkerProcess first({"--coordinator", "127.0.0.1:1", "--threads", "1", "--cache-dir",
                       (root_ / "cache-1").string(), "--health-listen", "127.0.0.1:0"},
                      (root_ / "stderr-1.txt").string());
  std::smatch m;
  const std::string line = first.ReadLineStartingWith("health on", std::chrono::seconds(30));
  ASSERT_TRUE(std::regex_search(line, m, std::regex(R"(^health on (127\.0\.0\.1:\d+)$)")))
      << line << first.Stderr();
  WorkerProcess second({"--coordinator", "127.0.0.1:1", "--threads", "1", "--cache-dir",
                        (root_ / "cache-2").string(), "--health-listen", m[1].str()},
                       (root_ / "stderr-2.txt").string());
  EXPECT_EQ(second.Wait(std::chrono::seconds(30)), 1);
  EXPECT_NE(second.Stderr().find("--health-listen"), std::string::npos) << second.Stderr();
}

TEST_F(WorkerMainTest, RegistersServesHealthAndMetricsAndStopsCleanlyOnSigterm) {
  FakeCoordinator coordinator;
  auto server = std::make_unique<FakeServer>(&coordinator);
  WorkerProcess worker({"--coordinator", server->address(), "--threads", "1", "--slots", "2",
                        "--cache-dir", (root_ / "cache").string(), "--worker-id", "w-1",
                        "--health-listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0"},
                       (root_ / "stderr.txt").string());
  // The bound ports come first (port 0 picks them), then the registration.
  std::smatch m;
  const std::string metrics_line = worker.ReadLine(std::chrono::seconds(60));
  ASSERT_TRUE(std::regex_search(metrics_line, m, std::regex(R"(^metrics on 127\.0\.0\.1:(\d+)$)")))
      << metrics_line << worker.Stderr();
  const int metrics_port = std::stoi(m[1].str());
  const std::string health_line = worker.ReadLine(std::chrono::seconds(60));
  ASSERT_TRUE(std::regex_search(health_line, m, std::regex(R"(^health on (127\.0\.0\.1:\d+)$)")))
      << health_line;
  const std::string health = m[1].str();
  EXPECT_EQ(worker.ReadLine(std::chrono::seconds(60)),
            "rtdiff-worker w-1 registered with " + server->address())
      << worker.Stderr();
  const auto received = coordinator.Received();
  ASSERT_FALSE(received.empty());
  EXPECT_EQ(received.front().register_().slots(), 2);
  EXPECT_EQ(received.front().register_().threads(), 1);
  EXPECT_EQ(received.front().register_().protocol_version(), 1);
  EXPECT_EQ(HealthStatus(health, ""), kServing);
  const std::string metrics = HttpGet(metrics_port, "/metrics");
  EXPECT_NE(metrics.find("rtdiff_worker_busy_slots 0"), std::string::npos) << metrics;

  // Coordinator gone: NOT_SERVING while reconnecting.
  server.reset();
  EXPECT_TRUE(WaitFor([&] { return HealthStatus(health, "") == kNotServing; }));

  worker.Signal(SIGTERM);
  EXPECT_EQ(worker.Wait(std::chrono::seconds(20)), 0) << worker.Stderr();
}

}  // namespace
}  // namespace rtdiff
