// SynthesisClient against a scripted SynthesisService in this process (a real gRPC server on
// loopback). The real coordinator never sends a malformed stream, so the client's own checks —
// exact N, order, dims, the summary, cancellation, deadlines, error codes — are tested here by a
// server that can be told to misbehave. The happy path against the real coordinator is in
// tests/e2e/service_e2e_test.cc.
#include "client/lib/synthesis_client.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "rtdiff/v1/synthesis.grpc.pb.h"

namespace rtdiff {
namespace {

constexpr int64_t kObsDim = 3, kActionDim = 2;

// A wire batch of `rows` transitions starting at stream position `first`; every float encodes its
// position so a test can check which rows arrived.
v1::SynthesizeResponse Batch(int64_t first, int64_t rows, int64_t obs_dim = kObsDim) {
  v1::SynthesizeResponse r;
  v1::TransitionBatch* b = r.mutable_batch();
  b->set_first_transition(first);
  b->set_rows(rows);
  b->set_obs_dim(obs_dim);
  b->set_action_dim(kActionDim);
  for (int64_t i = 0; i < rows; ++i) {
    const float t = static_cast<float>(first + i);
    for (int64_t j = 0; j < obs_dim; ++j) {
      b->add_observations(t + 0.1f * j);
      b->add_next_observations(t + 1 + 0.1f * j);
    }
    for (int64_t j = 0; j < kActionDim; ++j) b->add_actions(-t);
    b->add_rewards(0.5f * t);
    b->mutable_terminals()->push_back(static_cast<char>(i == rows - 1));
    b->mutable_timeouts()->push_back(0);
  }
  v1::Trajectory* traj = b->add_trajectories();
  traj->set_first_transition(first);
  traj->set_length(rows);
  traj->set_job(first);
  return r;
}

v1::SynthesizeResponse Summary(int64_t transitions) {
  v1::SynthesizeResponse r;
  v1::SynthesisSummary* s = r.mutable_summary();
  s->set_transitions(transitions);
  s->set_trajectories(2);
  s->set_jobs(3);
  s->set_jobs_retried(1);
  s->set_truncated_trajectories(4);
  s->add_length_histogram(0);
  s->add_length_histogram(7);
  s->set_wall_seconds(1.25);
  s->set_model("umaze@2");
  return r;
}

// Plays a script: the responses to send, then the status to end with. A script may instead hold
// the call open until the client goes away (`hold`), recording that it saw the cancellation.
class ScriptedService final : public v1::SynthesisService::Service {
 public:
  std::vector<v1::SynthesizeResponse> responses;
  grpc::Status end = grpc::Status::OK;
  // Calls after the first play these instead (when set), ending OK.
  std::optional<std::vector<v1::SynthesizeResponse>> later_responses;
  bool hold = false;  // after the responses, wait (bounded) for the client to cancel
  std::atomic<bool> saw_cancel{false};
  std::atomic<bool> finished{false};

  v1::SynthesizeRequest last_request() {
    std::lock_guard<std::mutex> lock(mu_);
    return requests_.back();
  }
  std::vector<v1::SynthesizeRequest> requests() {
    std::lock_guard<std::mutex> lock(mu_);
    return requests_;
  }

  grpc::Status ListModels(grpc::ServerContext*, const v1::ListModelsRequest*,
                          v1::ListModelsResponse* response) override {
    v1::ModelInfo* m = response->add_models();
    m->set_name("umaze");
    m->set_version("2");
    m->set_env_name("maze2d-umaze");
    m->set_direction("reverse");
    m->set_horizon(32);
    m->set_obs_dim(4);
    m->set_action_dim(2);
    m->set_has_ood_detector(true);
    m->set_digest("abc");
    response->add_models()->set_name("other");
    return grpc::Status::OK;
  }

  grpc::Status GetModel(grpc::ServerContext*, const v1::GetModelRequest* request,
                        v1::ModelInfo* response) override {
    if (request->model() != "umaze") {
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "no model named '" + request->model() + "'");
    }
    response->set_name("umaze");
    response->set_horizon(32);
    return grpc::Status::OK;
  }

  grpc::Status Synthesize(grpc::ServerContext* context, const v1::SynthesizeRequest* request,
                          grpc::ServerWriter<v1::SynthesizeResponse>* writer) override {
    bool later;
    {
      std::lock_guard<std::mutex> lock(mu_);
      requests_.push_back(*request);
      later = requests_.size() > 1 && later_responses.has_value();
    }
    for (const v1::SynthesizeResponse& r : later ? *later_responses : responses) {
      if (!writer->Write(r)) break;
    }
    if (later) return grpc::Status::OK;
    if (hold) {
      for (int i = 0; i < 500 && !context->IsCancelled(); ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    saw_cancel = context->IsCancelled();
    finished = true;
    return end;
  }

 private:
  std::mutex mu_;
  std::vector<v1::SynthesizeRequest> requests_;
};

// Batch(first, rows) as rows of job `job`, whose output began at `job_first`.
v1::SynthesizeResponse JobBatch(int64_t job, int64_t job_first, int64_t first, int64_t rows,
                                const std::string& model = "") {
  v1::SynthesizeResponse r = Batch(first, rows);
  r.mutable_batch()->set_job(job);
  r.mutable_batch()->set_job_first_transition(job_first);
  r.mutable_batch()->set_model(model);
  return r;
}

class SynthesisClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service_);
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port, 0);
    auto client = SynthesisClient::Create("127.0.0.1:" + std::to_string(port));
    ASSERT_TRUE(client.ok()) << client.status();
    client_ = std::move(client).value();
  }
  void TearDown() override { server_->Shutdown(std::chrono::system_clock::now()); }

  RemoteSynthesisRequest Request(int64_t n) const {
    RemoteSynthesisRequest r;
    r.model = "umaze";
    r.num_transitions = n;
    r.seed = 7;
    return r;
  }
  // Finished() is set by the handler; wait (bounded) for it after the client returned.
  bool ServerSawCancel() {
    for (int i = 0; i < 500 && !service_.finished; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return service_.finished && service_.saw_cancel;
  }

  ScriptedService service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<SynthesisClient> client_;
};

TEST_F(SynthesisClientTest, ExactStreamArrivesInOrderWithTheSummaryAndTheRequestAsSent) {
  service_.responses = {Batch(0, 4), Batch(4, 1), Batch(5, 5), Summary(10)};
  RemoteSynthesisRequest request = Request(10);
  request.options.noises_per_state = 4;
  request.options.ood_truncation = false;
  request.initial_states = FloatMatrix(2, kObsDim);
  request.initial_states.data = {1, 2, 3, 4, 5, 6};
  request.initial_terminal = {0, 1};

  std::vector<int64_t> offsets;
  auto result = client_->Synthesize(
      request,
      [&offsets](const TransitionBatch& run, int64_t offset) {
        offsets.push_back(offset);
        EXPECT_EQ(run.observations.at(0, 0), static_cast<float>(offset));
        EXPECT_EQ(run.trajectories.front().first_transition, 0);  // an index into the run
        return absl::OkStatus();
      },
      std::chrono::seconds(10));
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(offsets, (std::vector<int64_t>{0, 4, 5}));
  EXPECT_EQ(result->transitions, 10);
  EXPECT_EQ(result->trajectories, 2);
  EXPECT_EQ(result->jobs, 3);
  EXPECT_EQ(result->jobs_retried, 1);
  EXPECT_EQ(result->truncated, 4);
  EXPECT_EQ(result->length_histogram, (std::vector<int64_t>{0, 7}));
  EXPECT_EQ(result->wall_seconds, 1.25);
  EXPECT_EQ(result->model, "umaze@2");

  const v1::SynthesizeRequest sent = service_.last_request();
  EXPECT_EQ(sent.model(), "umaze");
  EXPECT_EQ(sent.num_transitions(), 10);
  EXPECT_EQ(sent.seed(), 7u);
  EXPECT_EQ(sent.options().noises_per_state(), 4);
  EXPECT_FALSE(sent.options().ood_truncation());
  EXPECT_EQ(sent.initial_states().rows(), 2);
  EXPECT_EQ(sent.initial_states().obs_dim(), kObsDim);
  EXPECT_EQ(sent.initial_states().values_size(), 6);
  EXPECT_EQ(sent.initial_states().values(5), 6.0f);
  ASSERT_EQ(sent.initial_states().terminal_size(), 2);
  EXPECT_TRUE(sent.initial_states().terminal(1));
}

TEST_F(SynthesisClientTest, SynthesizeAllGathersEveryRowAndShiftsTrajectoriesToStreamPositions) {
  service_.responses = {Batch(0, 3), Batch(3, 2), Summary(5)};
  RemoteSynthesisSummary summary;
  auto all = client_->SynthesizeAll(Request(5), std::chrono::seconds(10), &summary);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 5);
  EXPECT_EQ(all->observations.cols, kObsDim);
  for (int64_t t = 0; t < 5; ++t) {
    EXPECT_EQ(all->observations.at(t, 1), t + 0.1f);
    EXPECT_EQ(all->next_observations.at(t, 0), t + 1.0f);
    EXPECT_EQ(all->actions.at(t, 1), -static_cast<float>(t));
    EXPECT_EQ(all->rewards[t], 0.5f * t);
  }
  EXPECT_EQ(all->terminals, (std::vector<uint8_t>{0, 0, 1, 0, 1}));
  ASSERT_EQ(all->trajectories.size(), 2u);
  EXPECT_EQ(all->trajectories[1].first_transition, 3);
  EXPECT_EQ(summary.transitions, 5);
}

// Each broken stream: DATA_LOSS with the reason, and on_batch never sees a row past N.
struct BrokenStream {
  const char* name;
  std::vector<v1::SynthesizeResponse> responses;
  const char* message;
};

TEST_F(SynthesisClientTest, EveryBrokenStreamIsDataLossAndNoRowPastNReachesTheCaller) {
  v1::SynthesizeResponse short_rewards = Batch(0, 4);
  short_rewards.mutable_batch()->mutable_rewards()->RemoveLast();
  const std::vector<BrokenStream> cases = {
      {"short", {Batch(0, 4), Batch(4, 5), Summary(9)}, "received 9 transitions, asked for 10"},
      {"long", {Batch(0, 8), Batch(8, 5), Summary(13)}, "more than the 10 transitions"},
      {"gap", {Batch(0, 4), Batch(5, 6), Summary(10)}, "first_transition is 5, expected 4"},
      {"dims change", {Batch(0, 4), Batch(4, 6, kObsDim + 1), Summary(10)}, "disagree"},
      {"sizes disagree", {short_rewards, Batch(4, 6), Summary(10)}, "rewards has 3 values"},
      {"no summary", {Batch(0, 4), Batch(4, 6)}, "without a summary"},
      {"summary disagrees", {Batch(0, 4), Batch(4, 6), Summary(11)}, "summary says 11"},
      {"data after summary",
       {Batch(0, 4), Batch(4, 6), Summary(10), Batch(10, 1)},
       "after the summary"},
  };
  for (const BrokenStream& c : cases) {
    SCOPED_TRACE(c.name);
    service_.responses = c.responses;
    service_.finished = false;
    int64_t seen = 0;
    auto result = client_->Synthesize(
        Request(10),
        [&seen](const TransitionBatch& run, int64_t offset) {
          EXPECT_EQ(offset, seen);
          seen += run.size();
          return absl::OkStatus();
        },
        std::chrono::seconds(10));
    ASSERT_FALSE(result.ok());
    EXPECT_EQ(result.status().code(), absl::StatusCode::kDataLoss) << result.status();
    EXPECT_NE(result.status().message().find(c.message), absl::string_view::npos)
        << result.status();
    EXPECT_LE(seen, 10);
    ServerSawCancel();  // let the handler finish before the next case rewrites the script
  }
}

TEST_F(SynthesisClientTest, ServerErrorsKeepTheirCodeAndMessage) {
  service_.responses = {Batch(0, 2)};
  service_.end = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                              "options.noises_per_state must be >= 1, got 0");
  auto result = client_->SynthesizeAll(Request(10), std::chrono::seconds(10));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(), "options.noises_per_state must be >= 1, got 0");

  auto info = client_->GetModel("nope");
  EXPECT_EQ(info.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(info.status().message(), "no model named 'nope'");
}

TEST_F(SynthesisClientTest, UnavailableResumesAtTheLastJobAndEveryRowArrivesOnce) {
  // Job 0 is rows 0..3; job 1 (rows 4..6) is cut after two rows by UNAVAILABLE.
  service_.responses = {JobBatch(0, 0, 0, 4, "umaze@2"), JobBatch(1, 4, 4, 2)};
  service_.end = grpc::Status(grpc::StatusCode::UNAVAILABLE, "Socket closed");
  // The resumed stream re-sends job 1 from its start (rows 4..6, its record at 4), then job 2.
  service_.later_responses = std::vector<v1::SynthesizeResponse>{JobBatch(1, 4, 4, 3, "umaze@2"),
                                                                 JobBatch(2, 7, 7, 3), Summary(10)};
  std::vector<int64_t> offsets, record_starts;
  std::vector<float> firsts;
  auto result = client_->Synthesize(
      Request(10),
      [&](const TransitionBatch& run, int64_t offset) {
        offsets.push_back(offset);
        firsts.push_back(run.observations.at(0, 0));
        for (const TrajectoryRecord& t : run.trajectories) {
          record_starts.push_back(offset + t.first_transition);
        }
        return absl::OkStatus();
      },
      std::chrono::seconds(10));
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(offsets, (std::vector<int64_t>{0, 4, 6, 7}));
  EXPECT_EQ(firsts, (std::vector<float>{0, 4, 6, 7}));        // row 6 is the first one not yet seen
  EXPECT_EQ(record_starts, (std::vector<int64_t>{0, 4, 7}));  // job 1's record only once
  EXPECT_EQ(result->resumes, 1);
  EXPECT_EQ(result->transitions, 10);
  EXPECT_EQ(result->trajectories, 3);  // counted by the client over what it handed on
  const std::vector<v1::SynthesizeRequest> sent = service_.requests();
  ASSERT_EQ(sent.size(), 2u);
  EXPECT_FALSE(sent[0].has_resume());
  EXPECT_EQ(sent[1].model(), "umaze@2");  // pinned to the version the stream began with
  EXPECT_EQ(sent[1].resume().job(), 1);
  EXPECT_EQ(sent[1].resume().stream_offset(), 4);
  EXPECT_EQ(sent[1].seed(), 7);
}

TEST_F(SynthesisClientTest, AServerSideCancelIsResumedButTheCallersOwnCancelIsNot) {
  // A coordinator shutting down can reset the stream: CANCELLED the client did not ask for.
  service_.responses = {JobBatch(0, 0, 0, 4, "umaze@2")};
  service_.end = grpc::Status(grpc::StatusCode::CANCELLED, "Cancelled");
  service_.later_responses = std::vector<v1::SynthesizeResponse>{
      JobBatch(0, 0, 0, 4, "umaze@2"), JobBatch(1, 4, 4, 6), Summary(10)};  // from job 0 again
  auto resumed = client_->SynthesizeAll(Request(10), std::chrono::seconds(10));
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(resumed->size(), 10);
  EXPECT_EQ(service_.requests().size(), 2u);
  // The caller's callback asking to stop with CANCELLED is final.
  auto stopped = client_->Synthesize(
      Request(10), [](const TransitionBatch&, int64_t) { return absl::CancelledError("enough"); },
      std::chrono::seconds(10));
  EXPECT_EQ(stopped.status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(stopped.status().message(), "enough");
  EXPECT_EQ(service_.requests().size(), 3u);
}

TEST_F(SynthesisClientTest, UnavailableBeforeAnyRowRetriesFromTheStartUntilTheDeadline) {
  service_.end = grpc::Status(grpc::StatusCode::UNAVAILABLE, "no worker is connected");
  const auto start = std::chrono::steady_clock::now();
  auto result = client_->SynthesizeAll(Request(10), std::chrono::milliseconds(1500));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kUnavailable) << result.status();
  EXPECT_EQ(result.status().message(), "no worker is connected");
  const std::vector<v1::SynthesizeRequest> sent = service_.requests();
  EXPECT_GE(sent.size(), 3u);  // 100, 200, 400 ms backoff fit in 1.5 s
  for (const v1::SynthesizeRequest& r : sent) EXPECT_FALSE(r.has_resume());
  EXPECT_LT(seconds, 3.0);
}

TEST_F(SynthesisClientTest, CallbackErrorIsReturnedAndCancelsTheCallOnTheServer) {
  service_.responses = {Batch(0, 2), Batch(2, 2)};
  service_.hold = true;
  int calls = 0;
  auto result = client_->Synthesize(
      Request(10),
      [&calls](const TransitionBatch&, int64_t) {
        ++calls;
        return absl::ResourceExhaustedError("replay buffer full");
      },
      std::chrono::seconds(10));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(result.status().message(), "replay buffer full");
  EXPECT_EQ(calls, 1);
  EXPECT_TRUE(ServerSawCancel());
}

TEST_F(SynthesisClientTest, CancelFlagCancelsABlockedReadOnTheServerToo) {
  service_.responses = {Batch(0, 2)};
  service_.hold = true;  // then nothing more: the client blocks in Read until it cancels
  std::atomic<bool> cancel{false};
  auto result = client_->Synthesize(
      Request(10),
      [&cancel](const TransitionBatch&, int64_t) {
        cancel = true;
        return absl::OkStatus();
      },
      std::chrono::seconds(10), &cancel);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kCancelled) << result.status();
  EXPECT_TRUE(ServerSawCancel());
}

TEST_F(SynthesisClientTest, DeadlineEndsAStreamThatStalls) {
  service_.responses = {Batch(0, 2)};
  service_.hold = true;
  const auto start = std::chrono::steady_clock::now();
  auto result = client_->SynthesizeAll(Request(10), std::chrono::milliseconds(300));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kDeadlineExceeded) << result.status();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(4));
  EXPECT_TRUE(ServerSawCancel());
}

TEST_F(SynthesisClientTest, ListAndGetModelCarryEveryField) {
  auto models = client_->ListModels();
  ASSERT_TRUE(models.ok()) << models.status();
  ASSERT_EQ(models->size(), 2u);
  const RemoteModelInfo& m = models->front();
  EXPECT_EQ(m.name, "umaze");
  EXPECT_EQ(m.version, "2");
  EXPECT_EQ(m.env_name, "maze2d-umaze");
  EXPECT_EQ(m.direction, "reverse");
  EXPECT_EQ(m.horizon, 32);
  EXPECT_EQ(m.obs_dim, 4);
  EXPECT_EQ(m.action_dim, 2);
  EXPECT_TRUE(m.has_ood_detector);
  EXPECT_EQ(m.digest, "abc");
  EXPECT_EQ((*models)[1].name, "other");
  auto one = client_->GetModel("umaze");
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->horizon, 32);
}

TEST(SynthesisClientCreateTest, EmptyTargetIsRefusedAndAnUnreachableServerIsUnavailable) {
  EXPECT_EQ(SynthesisClient::Create("").status().code(), absl::StatusCode::kInvalidArgument);
  // Port 1 on loopback: nothing listens there (connection refused at once).
  auto client = SynthesisClient::Create("127.0.0.1:1");
  ASSERT_TRUE(client.ok());
  // Retried with backoff until the deadline, then the last UNAVAILABLE.
  const auto start = std::chrono::steady_clock::now();
  auto models = (*client)->ListModels(std::chrono::milliseconds(800));
  EXPECT_EQ(models.status().code(), absl::StatusCode::kUnavailable) << models.status();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(seconds, 0.3);  // 100 + 200 ms of backoff at least
  EXPECT_LT(seconds, 2.0);
}

}  // namespace
}  // namespace rtdiff
