// The Worker object in the test's own process, beside a real Coordinator on loopback: what
// `rtdiff-worker` runs, without the binary.
#include "worker/worker.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/lib/synthesis_client.h"
#include "common/checkpoint/checkpoint.h"
#include "common/synthesis/synthesizer.h"
#include "server/coordinator.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

// Polls `done` every 10 ms for up to 30 s.
template <typename F>
bool WaitFor(F done) {
  for (int i = 0; i < 3000; ++i) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return done();
}

TEST(WorkerTest, RegistersServesAStreamEqualToLocalSynthesisAndDrains) {
  testing::ScratchDir dir("worker_test");
  ASSERT_TRUE(testing::MakeTinyCheckpoint(dir.Path("repo/tiny/1")).ok());
  server::CoordinatorOptions coordinator_options;
  coordinator_options.listen = "127.0.0.1:0";
  coordinator_options.model_repo = dir.Path("repo");
  absl::StatusOr<std::unique_ptr<server::Coordinator>> coordinator =
      server::Coordinator::Start(coordinator_options);
  ASSERT_TRUE(coordinator.ok()) << coordinator.status();
  const std::string address = absl::StrCat("127.0.0.1:", (*coordinator)->port());

  WorkerOptions options;
  options.coordinator = address;
  options.worker_id = "in-process";
  options.threads = 1;
  options.slots = 2;
  options.cache_dir = dir.Path("cache");
  options.metrics_listen = "127.0.0.1:0";
  std::atomic<int> listening{0}, registered{0}, unregistered{0};
  std::atomic<int> metrics_port{-1};
  options.on_listening = [&](int metrics, int health) {
    EXPECT_EQ(registered.load(), 0) << "the ports are reported before the first registration";
    EXPECT_EQ(health, 0);
    metrics_port = metrics;
    ++listening;
  };
  options.on_registration_change = [&](bool up) { ++(up ? registered : unregistered); };
  absl::StatusOr<std::unique_ptr<Worker>> worker = Worker::Start(options);
  ASSERT_TRUE(worker.ok()) << worker.status();
  EXPECT_EQ(listening.load(), 1);
  EXPECT_GT(metrics_port.load(), 0);
  EXPECT_EQ((*worker)->metrics_port(), metrics_port.load());
  EXPECT_EQ((*worker)->threads(), 1);
  ASSERT_TRUE(WaitFor([&] { return registered.load() == 1 && (*coordinator)->serving(); }));

  RemoteSynthesisRequest request;
  request.model = "tiny";
  request.num_transitions = 150;
  request.seed = 7;
  request.options.ood_truncation = false;  // the tiny checkpoint has no detector
  request.options.states_per_job = 3;
  request.options.noises_per_state = 2;
  absl::StatusOr<std::unique_ptr<SynthesisClient>> client = SynthesisClient::Create(address);
  ASSERT_TRUE(client.ok()) << client.status();
  absl::StatusOr<TransitionBatch> remote =
      (*client)->SynthesizeAll(request, std::chrono::seconds(60));
  ASSERT_TRUE(remote.ok()) << remote.status();

  absl::StatusOr<Checkpoint> checkpoint = LoadCheckpoint(dir.Path("repo/tiny/1"));
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  absl::StatusOr<std::unique_ptr<Synthesizer>> local =
      MakeSynthesizer(std::move(checkpoint).value(), request.options);
  ASSERT_TRUE(local.ok()) << local.status();
  absl::StatusOr<TransitionBatch> expected = (*local)->Synthesize(150, 7, nullptr, nullptr);
  ASSERT_TRUE(expected.ok()) << expected.status();
  EXPECT_EQ(remote->observations.data, expected->observations.data);
  EXPECT_EQ(remote->actions.data, expected->actions.data);
  EXPECT_EQ(remote->rewards, expected->rewards);

  (*worker)->Drain(absl::Seconds(5));
  (*worker)->Wait();
  EXPECT_EQ(unregistered.load(), 1);
  EXPECT_TRUE(WaitFor([&] { return !(*coordinator)->serving(); }));
  (*worker)->Wait();  // idempotent
}

TEST(WorkerTest, StartRefusesWhatCannotStartNamingTheFlag) {
  testing::ScratchDir dir("worker_test");
  WorkerOptions options;
  options.coordinator = "127.0.0.1:1";
  options.worker_id = "w";
  options.threads = 1;
  options.cache_dir = "";
  EXPECT_EQ(Worker::Start(options).status().message().find("--cache-dir: "), 0u);
  options.cache_dir = dir.Path("cache");
  options.metrics_listen = "127.0.0.1:99999";
  absl::StatusOr<std::unique_ptr<Worker>> bad = Worker::Start(options);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message().find("--metrics-listen: "), 0u) << bad.status();
  options.metrics_listen = "";
  options.coordinator = "";
  EXPECT_EQ(Worker::Start(options).status().message().find("--coordinator: "), 0u);
}

}  // namespace
}  // namespace rtdiff
