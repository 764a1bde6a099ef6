// The coordinator in-process on a loopback port, driven over real gRPC: health, model listing,
// checkpoint fetching, the worker protocol's checks, and Synthesize end to end with fake workers
// (threads in this test) that run a real Synthesizer on a tiny checkpoint.
#include "server/coordinator.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <future>
#include <limits>
#include <map>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/base/sha256.h"
#include "common/checkpoint/checkpoint.h"
#include "common/rpc/wire_format.h"
#include "common/synthesis/synthesizer.h"
#include "rtdiff/v1/synthesis.grpc.pb.h"
#include "rtdiff/v1/worker.grpc.pb.h"
#include "server/worker_gateway.h"
#include "server/worker_registry.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/probes.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff::server {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::seconds;

using rtdiff::testing::HealthStatus;
using rtdiff::testing::HttpGet;
using rtdiff::testing::kNotServing;
using rtdiff::testing::kServing;
using rtdiff::testing::WaitFor;

std::chrono::system_clock::time_point In(milliseconds d) {
  return std::chrono::system_clock::now() + d;
}

// A worker: registers, then runs every assigned job inline with `synthesizer` (one slot).
class FakeWorker {
 public:
  enum class Behavior {
    kServe,          // runs jobs and returns their results
    kDieOnFirstJob,  // sends part of its first job's result, then breaks its stream
    kHoldJobs,       // accepts jobs, never answers
    kSendNaN,        // returns its results with one observation replaced by NaN
  };

  FakeWorker(std::shared_ptr<grpc::Channel> channel, std::string id, Behavior behavior,
             const Synthesizer* synthesizer, int protocol_version = 1)
      : stub_(v1::WorkerGateway::NewStub(std::move(channel))),
        id_(std::move(id)),
        behavior_(behavior),
        synthesizer_(synthesizer),
        protocol_version_(protocol_version) {
    thread_ = std::thread([this] { Run(); });
  }
  ~FakeWorker() { Stop(); }

  void Stop() {
    context_.TryCancel();
    if (thread_.joinable()) thread_.join();
  }

  std::vector<v1::CoordinatorMessage> received() const {
    absl::MutexLock lock(&mu_);
    return received_;
  }
  bool ended() const {
    absl::MutexLock lock(&mu_);
    return ended_;
  }
  grpc::Status status() const {
    absl::MutexLock lock(&mu_);
    return status_;
  }
  int jobs_received() const {
    int n = 0;
    for (const auto& m : received()) n += m.has_job();
    return n;
  }
  std::string last_job_id() const {
    std::string id;
    for (const auto& m : received()) {
      if (m.has_job()) id = m.job().job_id();
    }
    return id;
  }
  bool cancel_received(const std::string& job_id) const {
    for (const auto& m : received()) {
      if (m.has_cancel() && m.cancel().job_id() == job_id) return true;
    }
    return false;
  }

 private:
  void Run() {
    auto stream = stub_->Connect(&context_);
    v1::WorkerMessage hello;
    v1::RegisterWorker* r = hello.mutable_register_();
    r->set_worker_id(id_);
    r->set_slots(1);
    r->set_threads(1);
    r->set_version("test");
    r->set_protocol_version(protocol_version_);
    stream->Write(hello);
    v1::CoordinatorMessage message;
    while (stream->Read(&message)) {
      {
        absl::MutexLock lock(&mu_);
        received_.push_back(message);
      }
      if (!message.has_job() || behavior_ == Behavior::kHoldJobs) continue;
      const v1::JobAssignment& job = message.job();
      absl::StatusOr<TransitionBatch> batch =
          synthesizer_->RunJob(job.request_seed(), job.job_index(), nullptr);
      if (!batch.ok()) {
        ADD_FAILURE() << batch.status();
        break;
      }
      if (behavior_ == Behavior::kSendNaN && batch->size() > 0) {
        batch->observations.data[0] = std::numeric_limits<float>::quiet_NaN();
      }
      std::vector<v1::TransitionBatch> wire = ToWireBatches(*batch, 0, 7);  // several chunks
      for (size_t i = 0; i < wire.size(); ++i) {
        v1::WorkerMessage out;
        v1::JobResultChunk* chunk = out.mutable_result();
        chunk->set_job_id(job.job_id());
        *chunk->mutable_batch() = std::move(wire[i]);
        chunk->set_last(i + 1 == wire.size());
        if (chunk->last()) chunk->set_sampler_steps(2);
        stream->Write(out);
        if (behavior_ == Behavior::kDieOnFirstJob) {
          context_.TryCancel();
          break;
        }
      }
    }
    const grpc::Status status = stream->Finish();
    absl::MutexLock lock(&mu_);
    status_ = status;
    ended_ = true;
  }

  std::unique_ptr<v1::WorkerGateway::Stub> stub_;
  const std::string id_;
  const Behavior behavior_;
  const Synthesizer* const synthesizer_;
  const int protocol_version_;
  grpc::ClientContext context_;
  std::thread thread_;
  mutable absl::Mutex mu_;
  std::vector<v1::CoordinatorMessage> received_ ABSL_GUARDED_BY(mu_);
  grpc::Status status_ ABSL_GUARDED_BY(mu_);
  bool ended_ ABSL_GUARDED_BY(mu_) = false;
};

struct Stream {
  grpc::Status status;
  TransitionBatch batch;
  std::optional<v1::SynthesisSummary> summary;
  int messages = 0;
};

class CoordinatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    repo_ = scratch_.path().string();
    model_dir_ = (fs::path(repo_) / "maze" / "1").string();
    ASSERT_TRUE(testing::MakeTinyCheckpoint(model_dir_).ok());
  }

  void StartCoordinator(int64_t heartbeat_ms = 5000,
                        absl::Duration register_timeout = absl::Seconds(10)) {
    CoordinatorOptions options;
    options.listen = "127.0.0.1:0";
    options.model_repo = repo_;
    options.register_timeout = register_timeout;
    options.heartbeat_ms = heartbeat_ms;
    auto coordinator = Coordinator::Start(options);
    ASSERT_TRUE(coordinator.ok()) << coordinator.status();
    coordinator_ = std::move(coordinator).value();
    ASSERT_GT(coordinator_->port(), 0);
    target_ = absl::StrCat("127.0.0.1:", coordinator_->port());
    channel_ = grpc::CreateChannel(target_, grpc::InsecureChannelCredentials());
    synthesis_ = v1::SynthesisService::NewStub(channel_);
  }

  void TearDown() override {
    workers_.clear();
    if (coordinator_ != nullptr) coordinator_->Shutdown(absl::Seconds(2));
  }

  FakeWorker& AddWorker(FakeWorker::Behavior behavior, int protocol_version = 1) {
    workers_.push_back(std::make_unique<FakeWorker>(channel_, absl::StrCat("w", workers_.size()),
                                                    behavior, synthesizer(), protocol_version));
    return *workers_.back();
  }

  // K = 2 states × n = 2 noises × L = 4: 16 transitions per job; 2 Heun steps; no OOD detector.
  static SynthesisOptions Options() {
    SynthesisOptions o;
    o.sampling_steps = 2;
    o.ood_truncation = false;
    o.states_per_job = 2;
    o.noises_per_state = 2;
    return o;
  }

  const Synthesizer* synthesizer() {
    if (synthesizer_ == nullptr) {
      auto checkpoint = LoadCheckpoint(model_dir_);
      EXPECT_TRUE(checkpoint.ok()) << checkpoint.status();
      auto s = MakeSynthesizer(std::move(checkpoint).value(), Options());
      EXPECT_TRUE(s.ok()) << s.status();
      synthesizer_ = std::move(s).value();
    }
    return synthesizer_.get();
  }

  v1::SynthesizeRequest Request(int64_t n, uint64_t seed) const {
    v1::SynthesizeRequest request;
    request.set_model("maze");
    request.set_num_transitions(n);
    request.set_seed(seed);
    *request.mutable_options() = ToWireOptions(Options());
    return request;
  }

  Stream Synthesize(const v1::SynthesizeRequest& request, grpc::ClientContext* context = nullptr) {
    grpc::ClientContext own;
    if (context == nullptr) {
      context = &own;
      context->set_deadline(In(seconds(60)));
    }
    Stream out;
    out.batch = TransitionBatch::Empty(4, 2);
    auto reader = synthesis_->Synthesize(context, request);
    v1::SynthesizeResponse response;
    while (reader->Read(&response)) {
      ++out.messages;
      if (response.has_summary()) {
        out.summary = response.summary();
      } else {
        EXPECT_FALSE(out.summary.has_value()) << "batch after the summary";
        const absl::Status appended = AppendWireBatch(response.batch(), 0, &out.batch);
        EXPECT_TRUE(appended.ok()) << appended;
      }
    }
    out.status = reader->Finish();
    return out;
  }

  testing::ScratchDir scratch_{"server_coordinator"};  // first: outlives what uses its files
  std::string repo_, model_dir_, target_;
  std::unique_ptr<Synthesizer> synthesizer_;
  std::unique_ptr<Coordinator> coordinator_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::SynthesisService::Stub> synthesis_;
  std::vector<std::unique_ptr<FakeWorker>> workers_;
};

TEST_F(CoordinatorTest, HealthIsServingOnlyWhileAWorkerIsConnected) {
  StartCoordinator();
  EXPECT_EQ(HealthStatus(target_, kSynthesisServiceName), kNotServing);
  EXPECT_EQ(HealthStatus(target_, ""), kNotServing);
  FakeWorker& worker = AddWorker(FakeWorker::Behavior::kHoldJobs);
  EXPECT_TRUE(WaitFor([&] { return HealthStatus(target_, kSynthesisServiceName) == kServing; }));
  EXPECT_EQ(HealthStatus(target_, ""), kServing);
  EXPECT_TRUE(coordinator_->serving());
  worker.Stop();  // the last worker leaves
  EXPECT_TRUE(WaitFor([&] { return HealthStatus(target_, kSynthesisServiceName) == kNotServing; }));
  EXPECT_EQ(HealthStatus(target_, ""), kNotServing);
}

TEST_F(CoordinatorTest, ASilentWorkerIsDroppedAfterThreeHeartbeatIntervals) {
  StartCoordinator(/*heartbeat_ms=*/100);
  FakeWorker& worker = AddWorker(FakeWorker::Behavior::kHoldJobs);  // never heartbeats
  EXPECT_TRUE(WaitFor([&] { return worker.ended(); }));
  EXPECT_EQ(worker.status().error_code(), grpc::StatusCode::UNAVAILABLE)
      << worker.status().error_message();
  ASSERT_FALSE(worker.received().empty());
  EXPECT_EQ(worker.received()[0].registered().heartbeat_interval_ms(), 100);
  EXPECT_TRUE(WaitFor([&] { return !coordinator_->serving(); }));
}

TEST_F(CoordinatorTest, ListsAndResolvesModelsOverLoopback) {
  ASSERT_TRUE(testing::MakeTinyCheckpoint((fs::path(repo_) / "maze" / "2").string()).ok());
  StartCoordinator();
  grpc::ClientContext list_context;
  list_context.set_deadline(In(seconds(10)));
  v1::ListModelsResponse list;
  ASSERT_TRUE(synthesis_->ListModels(&list_context, {}, &list).ok());
  ASSERT_EQ(list.models_size(), 2);
  EXPECT_EQ(list.models(0).version(), "1");
  EXPECT_EQ(list.models(1).version(), "2");

  grpc::ClientContext get_context;
  get_context.set_deadline(In(seconds(10)));
  v1::GetModelRequest get;
  get.set_model("maze");
  v1::ModelInfo info;
  ASSERT_TRUE(synthesis_->GetModel(&get_context, get, &info).ok());
  EXPECT_EQ(info.version(), "2");
  EXPECT_EQ(info.obs_dim(), 4);
  EXPECT_EQ(info.digest().size(), 64u);

  grpc::ClientContext missing_context;
  missing_context.set_deadline(In(seconds(10)));
  get.set_model("nope@1");
  const grpc::Status missing = synthesis_->GetModel(&missing_context, get, &info);
  EXPECT_EQ(missing.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(missing.error_message().find("nope@1"), std::string::npos);
}

// A worker gets a checkpoint only while it holds a job that needs it, and then every file of it,
// verifiably; anyone else (an unregistered id, a worker without such a job) is refused.
TEST_F(CoordinatorTest, FetchCheckpointServesEveryFileOnlyToAWorkerHoldingAJobForIt) {
  StartCoordinator();
  grpc::ClientContext get_context;
  get_context.set_deadline(In(seconds(10)));
  v1::GetModelRequest get;
  get.set_model("maze@1");
  v1::ModelInfo info;
  ASSERT_TRUE(synthesis_->GetModel(&get_context, get, &info).ok());

  auto gateway = v1::WorkerGateway::NewStub(channel_);
  auto fetch = [&](const std::string& worker_id, const std::string& digest,
                   std::map<std::string, std::string>* files,
                   std::map<std::string, std::string>* digests, std::vector<std::string>* order) {
    grpc::ClientContext context;
    context.set_deadline(In(seconds(10)));
    v1::FetchCheckpointRequest request;
    request.set_model("maze@1");
    request.set_digest(digest);
    request.set_worker_id(worker_id);
    auto reader = gateway->FetchCheckpoint(&context, request);
    v1::CheckpointChunk chunk;
    while (reader->Read(&chunk)) {
      EXPECT_LE(chunk.data().size(), static_cast<size_t>(1 << 20));
      if ((*files).count(chunk.file_name()) == 0) order->push_back(chunk.file_name());
      EXPECT_EQ(chunk.offset(), static_cast<int64_t>((*files)[chunk.file_name()].size()));
      (*files)[chunk.file_name()] += chunk.data();
      (*digests)[chunk.file_name()] = chunk.file_sha256();
      EXPECT_GE(chunk.file_size(), chunk.offset() + static_cast<int64_t>(chunk.data().size()));
    }
    return reader->Finish();
  };
  std::vector<std::string> order;
  std::map<std::string, std::string> files, digests;
  // Before any job: nobody may fetch it, registered or not.
  FakeWorker& worker = AddWorker(FakeWorker::Behavior::kHoldJobs);
  ASSERT_TRUE(WaitFor([&] { return coordinator_->serving(); }));
  grpc::Status refused = fetch("w0", info.digest(), &files, &digests, &order);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::PERMISSION_DENIED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("holds no job"), std::string::npos);
  EXPECT_TRUE(files.empty());
  refused = fetch("stranger", info.digest(), &files, &digests, &order);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::PERMISSION_DENIED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("no registered worker 'stranger'"), std::string::npos);

  grpc::ClientContext client_context;
  client_context.set_deadline(In(seconds(60)));
  std::thread client([&] { Synthesize(Request(10, 1), &client_context); });
  ASSERT_TRUE(WaitFor([&] { return worker.jobs_received() == 1; }));
  ASSERT_TRUE(fetch("w0", info.digest(), &files, &digests, &order).ok());
  ASSERT_FALSE(order.empty());
  EXPECT_EQ(order[0], "manifest.json");
  EXPECT_EQ(Sha256Hex(files["manifest.json"].data(), files["manifest.json"].size()), info.digest());
  EXPECT_EQ(files.size(), 4u);
  for (const auto& [name, bytes] : files) {
    if (name == "manifest.json") continue;
    EXPECT_EQ(Sha256Hex(bytes.data(), bytes.size()), digests[name]) << name;
    EXPECT_EQ(static_cast<int64_t>(bytes.size()),
              static_cast<int64_t>(fs::file_size(fs::path(model_dir_) / name)));
  }
  std::map<std::string, std::string> other;
  // A digest its job does not need, while it holds that job: refused too.
  refused = fetch("w0", std::string(64, 'f'), &other, &digests, &order);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::PERMISSION_DENIED) << refused.error_message();
  EXPECT_TRUE(other.empty());
  client_context.TryCancel();
  client.join();
}

// A heartbeat far beyond what 256 slots could list ends the worker's stream.
TEST_F(CoordinatorTest, AnOversizedHeartbeatEndsTheWorkersStream) {
  StartCoordinator();
  auto gateway = v1::WorkerGateway::NewStub(channel_);
  grpc::ClientContext context;
  context.set_deadline(In(seconds(20)));
  auto stream = gateway->Connect(&context);
  v1::WorkerMessage hello;
  hello.mutable_register_()->set_worker_id("big");
  hello.mutable_register_()->set_slots(1);
  hello.mutable_register_()->set_protocol_version(1);
  ASSERT_TRUE(stream->Write(hello));
  v1::CoordinatorMessage registered;
  ASSERT_TRUE(stream->Read(&registered));
  ASSERT_TRUE(registered.has_registered());
  v1::WorkerMessage beat;
  for (int i = 0; i < 4000; ++i) {
    v1::JobProgress* job = beat.mutable_heartbeat()->add_jobs();
    job->set_job_id(std::string(40, 'j') + std::to_string(i));
    job->set_progress(i);
  }
  ASSERT_GT(beat.heartbeat().ByteSizeLong(), static_cast<size_t>(kMaxHeartbeatBytes));
  stream->Write(beat);
  v1::CoordinatorMessage ignored;
  while (stream->Read(&ignored)) {
  }
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("a heartbeat of"), std::string::npos);
  EXPECT_TRUE(WaitFor([&] { return !coordinator_->serving(); }));
}

TEST_F(CoordinatorTest, ConnectRefusesAnotherProtocolVersionAndAnythingBeforeRegister) {
  StartCoordinator();
  FakeWorker& old = AddWorker(FakeWorker::Behavior::kServe, /*protocol_version=*/2);
  EXPECT_TRUE(WaitFor([&] { return old.ended(); }));
  EXPECT_EQ(old.status().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(old.status().error_message().find("protocol_version 2"), std::string::npos)
      << old.status().error_message();
  EXPECT_TRUE(old.received().empty());

  auto gateway = v1::WorkerGateway::NewStub(channel_);
  grpc::ClientContext context;
  context.set_deadline(In(seconds(10)));
  auto stream = gateway->Connect(&context);
  v1::WorkerMessage heartbeat;
  heartbeat.mutable_heartbeat()->set_sequence(1);
  stream->Write(heartbeat);
  v1::CoordinatorMessage message;
  EXPECT_FALSE(stream->Read(&message));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(status.error_message().find("register"), std::string::npos);

  // A worker claiming more slots than any rtdiff-worker may have (to draw every job) is refused.
  for (int slots : {0, kMaxWorkerSlots + 1}) {
    grpc::ClientContext greedy_context;
    greedy_context.set_deadline(In(seconds(10)));
    auto greedy = gateway->Connect(&greedy_context);
    v1::WorkerMessage hello;
    hello.mutable_register_()->set_worker_id("greedy");
    hello.mutable_register_()->set_protocol_version(kWorkerProtocolVersion);
    hello.mutable_register_()->set_slots(slots);
    greedy->Write(hello);
    v1::CoordinatorMessage reply;
    while (greedy->Read(&reply)) {
    }
    const grpc::Status refused = greedy->Finish();
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << slots;
    EXPECT_NE(refused.error_message().find("RegisterWorker.slots must be in 1..256"),
              std::string::npos)
        << refused.error_message();
  }
}

TEST_F(CoordinatorTest, AConnectStreamThatNeverRegistersIsEndedAfterTheRegistrationTimeout) {
  StartCoordinator(/*heartbeat_ms=*/5000, /*register_timeout=*/absl::Milliseconds(500));
  auto gateway = v1::WorkerGateway::NewStub(channel_);
  grpc::ClientContext context;
  context.set_deadline(In(seconds(10)));
  const auto start = std::chrono::steady_clock::now();
  auto stream = gateway->Connect(&context);  // and then silence
  v1::CoordinatorMessage message;
  EXPECT_FALSE(stream->Read(&message));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  EXPECT_NE(status.error_message().find("no register message within 500ms"), std::string::npos)
      << status.error_message();
  EXPECT_LT(std::chrono::steady_clock::now() - start, seconds(5));
  // A worker that registers in time stays.
  FakeWorker& worker = AddWorker(FakeWorker::Behavior::kServe);
  EXPECT_TRUE(WaitFor([&] { return coordinator_->serving(); }));
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  EXPECT_FALSE(worker.ended());
}

TEST_F(CoordinatorTest, SynthesizeRefusesBadRequestsWithTheirStatus) {
  StartCoordinator();
  Stream no_worker = Synthesize(Request(10, 1));
  EXPECT_EQ(no_worker.status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(no_worker.messages, 0);

  AddWorker(FakeWorker::Behavior::kServe);
  ASSERT_TRUE(WaitFor([&] { return coordinator_->serving(); }));
  v1::SynthesizeRequest unknown = Request(10, 1);
  unknown.set_model("nope");
  EXPECT_EQ(Synthesize(unknown).status.error_code(), grpc::StatusCode::NOT_FOUND);
  Stream zero = Synthesize(Request(0, 1));
  EXPECT_EQ(zero.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(zero.status.error_message().find("num_transitions"), std::string::npos);
  v1::SynthesizeRequest ood = Request(10, 1);
  ood.mutable_options()->set_ood_truncation(true);
  EXPECT_EQ(Synthesize(ood).status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

// The stream of `n` transitions with `seed` is what local synthesis gives, bit for bit.
void ExpectSameAsLocal(const Synthesizer& synthesizer, const Stream& stream, int64_t n,
                       uint64_t seed) {
  auto local = synthesizer.Synthesize(n, seed, nullptr, nullptr);
  ASSERT_TRUE(local.ok()) << local.status();
  const TransitionBatch& got = stream.batch;
  ASSERT_EQ(got.size(), n);
  EXPECT_EQ(got.observations.data, local->observations.data);
  EXPECT_EQ(got.actions.data, local->actions.data);
  EXPECT_EQ(got.rewards, local->rewards);
  EXPECT_EQ(got.next_observations.data, local->next_observations.data);
  EXPECT_EQ(got.terminals, local->terminals);
  EXPECT_EQ(got.timeouts, local->timeouts);
  ASSERT_EQ(got.trajectories.size(), local->trajectories.size());
  for (size_t i = 0; i < got.trajectories.size(); ++i) {
    const TrajectoryRecord &a = got.trajectories[i], &b = local->trajectories[i];
    EXPECT_EQ(
        std::tie(a.job, a.job_seed, a.state_index, a.noise_index, a.length, a.first_transition),
        std::tie(b.job, b.job_seed, b.state_index, b.noise_index, b.length, b.first_transition))
        << "trajectory " << i;
  }
  ASSERT_TRUE(stream.summary.has_value());
  EXPECT_EQ(stream.summary->transitions(), n);
  EXPECT_EQ(stream.summary->model(), "maze@1");
  EXPECT_EQ(stream.summary->trajectories(), static_cast<int64_t>(local->trajectories.size()));
}

TEST_F(CoordinatorTest, StreamEqualsLocalSynthesisEvenWhenAWorkerDiesMidJob) {
  StartCoordinator();
  FakeWorker& doomed = AddWorker(FakeWorker::Behavior::kDieOnFirstJob);
  ASSERT_TRUE(WaitFor([&] { return coordinator_->serving(); }));
  AddWorker(FakeWorker::Behavior::kServe);
  const int64_t n = 50;  // 16 per job: jobs 0..3, the last one cut to 2
  Stream stream = Synthesize(Request(n, 42));
  ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();
  EXPECT_GE(doomed.jobs_received(), 1);
  ExpectSameAsLocal(*synthesizer(), stream, n, 42);
  EXPECT_EQ(stream.summary->jobs(), 4);
  EXPECT_GE(stream.summary->jobs_retried(), 1);

  const std::string metrics = coordinator_->MetricsText();
  // The request is counted when the coordinator's side of the call is done, a moment after the
  // client saw its end.
  EXPECT_TRUE(WaitFor([&] {
    return coordinator_->MetricsText().find("rtdiff_requests_total{status=\"OK\"} 1") !=
           std::string::npos;
  })) << metrics;
  EXPECT_NE(metrics.find("rtdiff_transitions_total 50"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("rtdiff_workers_connected 1"), std::string::npos) << metrics;
}

// A worker that returns NaN is disconnected; its job runs again on the honest worker and the
// stream is still exactly the local one.
TEST_F(CoordinatorTest, AWorkerSendingNaNIsDisconnectedAndTheStreamIsStillTheLocalOne) {
  StartCoordinator();
  FakeWorker& liar = AddWorker(FakeWorker::Behavior::kSendNaN);
  ASSERT_TRUE(WaitFor([&] { return coordinator_->serving(); }));
  AddWorker(FakeWorker::Behavior::kServe);
  const int64_t n = 50;
  Stream stream = Synthesize(Request(n, 43));
  ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();
  ExpectSameAsLocal(*synthesizer(), stream, n, 43);
  EXPECT_GE(stream.summary->jobs_retried(), 1);
  EXPECT_GE(liar.jobs_received(), 1);
  // Disconnected: its stream ends (INVALID_ARGUMENT naming the value, or CANCELLED when a write
  // to it was in flight) and only the honest worker stays registered.
  ASSERT_TRUE(WaitFor([&] { return liar.ended(); }));
  EXPECT_FALSE(liar.status().ok());
  if (liar.status().error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
    EXPECT_NE(liar.status().error_message().find("observations of transition 0 is not finite"),
              std::string::npos)
        << liar.status().error_message();
  }
  EXPECT_TRUE(WaitFor([&] {
    return coordinator_->MetricsText().find("rtdiff_workers_connected 1") != std::string::npos;
  })) << coordinator_->MetricsText();
}

TEST_F(CoordinatorTest, ClientCancelAndDeadlineCancelTheJobsOnTheWorker) {
  StartCoordinator();
  FakeWorker& worker = AddWorker(FakeWorker::Behavior::kHoldJobs);
  ASSERT_TRUE(WaitFor([&] { return coordinator_->serving(); }));

  grpc::ClientContext context;
  context.set_deadline(In(seconds(60)));
  std::thread client([&] {
    Stream s = Synthesize(Request(10, 1), &context);
    EXPECT_EQ(s.status.error_code(), grpc::StatusCode::CANCELLED);
  });
  ASSERT_TRUE(WaitFor([&] { return worker.jobs_received() == 1; }));
  context.TryCancel();
  client.join();
  const std::string first_job = worker.last_job_id();
  EXPECT_TRUE(WaitFor([&] { return worker.cancel_received(first_job); })) << first_job;

  grpc::ClientContext expiring;
  expiring.set_deadline(In(milliseconds(500)));
  Stream expired = Synthesize(Request(10, 2), &expiring);
  EXPECT_EQ(expired.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  ASSERT_TRUE(WaitFor([&] { return worker.jobs_received() == 2; }));
  const std::string second_job = worker.last_job_id();
  EXPECT_TRUE(WaitFor([&] { return worker.cancel_received(second_job); })) << second_job;
  EXPECT_NE(second_job, first_job);
  EXPECT_TRUE(WaitFor([&] {
    return coordinator_->MetricsText().find(
               "rtdiff_requests_total{status=\"DEADLINE_EXCEEDED\"} 1") != std::string::npos;
  }));
  EXPECT_NE(coordinator_->MetricsText().find("rtdiff_requests_total{status=\"CANCELLED\"} 1"),
            std::string::npos);
}

}  // namespace
}  // namespace rtdiff::server
