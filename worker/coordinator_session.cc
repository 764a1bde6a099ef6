#include "worker/coordinator_session.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/rpc/job_messages.h"
#include "common/rpc/wire_format.h"
#include "rtdiff/v1/worker.grpc.pb.h"

namespace rtdiff {

class CoordinatorSession::Stream {
 public:
  explicit Stream(
      std::unique_ptr<grpc::ClientReaderWriter<v1::WorkerMessage, v1::CoordinatorMessage>> rw)
      : rw_(std::move(rw)) {}
  bool Write(const v1::WorkerMessage& message) { return rw_->Write(message); }
  bool Read(v1::CoordinatorMessage* message) { return rw_->Read(message); }
  bool WritesDone() { return rw_->WritesDone(); }
  grpc::Status Finish() { return rw_->Finish(); }

 private:
  std::unique_ptr<grpc::ClientReaderWriter<v1::WorkerMessage, v1::CoordinatorMessage>> rw_;
};

std::shared_ptr<grpc::Channel> MakeCoordinatorChannel(const std::string& address,
                                                      const TransportOptions& transport) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 5000);
  args.SetMaxReceiveMessageSize(64 << 20);
  // Notice a vanished coordinator (no RST, e.g. a partition) within ~15 s. rtdiff-coordinator
  // accepts pings every >= 5 s (GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS).
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  return grpc::CreateCustomChannel(address, MakeChannelCredentials(transport), args);
}

absl::StatusOr<std::unique_ptr<CoordinatorSession>> CoordinatorSession::Create(
    const Options& options, std::shared_ptr<grpc::Channel> channel,
    std::unique_ptr<JobRunner> runner) {
  auto bad = [](const char* field, int64_t value, const char* want) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be ", want, ", got ", value));
  };
  if (options.coordinator.empty()) return absl::InvalidArgumentError("coordinator is required");
  if (options.worker_id.empty()) return absl::InvalidArgumentError("worker_id is required");
  if (options.threads < 1) return bad("threads", options.threads, ">= 1");
  if (options.initial_backoff_ms <= 0)
    return bad("initial_backoff_ms", options.initial_backoff_ms, "> 0");
  if (options.max_backoff_ms < options.initial_backoff_ms) {
    return bad("max_backoff_ms", options.max_backoff_ms, ">= initial_backoff_ms");
  }
  if (options.register_timeout_ms <= 0) {
    return bad("register_timeout_ms", options.register_timeout_ms, "> 0");
  }
  if (options.default_heartbeat_interval_ms <= 0) {
    return bad("default_heartbeat_interval_ms", options.default_heartbeat_interval_ms, "> 0");
  }
  if (channel == nullptr) return absl::InvalidArgumentError("no channel to the coordinator");
  if (runner == nullptr) return absl::InvalidArgumentError("no job runner");
  return std::unique_ptr<CoordinatorSession>(
      new CoordinatorSession(options, std::move(channel), std::move(runner)));
}

CoordinatorSession::CoordinatorSession(const Options& options,
                                       std::shared_ptr<grpc::Channel> channel,
                                       std::unique_ptr<JobRunner> runner)
    : options_(options),
      channel_(std::move(channel)),
      runner_(std::move(runner)),
      jitter_rng_(std::random_device{}()) {}

CoordinatorSession::~CoordinatorSession() {
  Stop();
  runner_->Shutdown();
}

void CoordinatorSession::Drain(absl::Duration grace) {
  {
    absl::MutexLock lock(&mu_);
    if (stopping_ || draining_) return;
    draining_ = true;
    if (!session_open_ || !registered_) {  // no session holds jobs: just stop
      stopping_ = true;
      if (context_ != nullptr) context_->TryCancel();
      return;
    }
    outbox_.emplace_back().mutable_draining();
  }
  const int handed_back = runner_->CancelQueued();
  spdlog::info("draining: {} queued jobs handed back, {} running; waiting up to {}", handed_back,
               runner_->busy_slots(), absl::FormatDuration(grace));
  if (!runner_->WaitIdle(grace)) {
    spdlog::warn("draining: jobs still running after {}; handing them back",
                 absl::FormatDuration(grace));
    runner_->CancelAll();
    if (!runner_->WaitIdle(absl::Seconds(10))) spdlog::warn("draining: jobs did not stop");
  }
  // Every outcome is in the outbox now; the writer half-closes once it has sent them, and the
  // coordinator then ends the stream.
  absl::MutexLock lock(&mu_);
  finishing_ = true;
  auto ended = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !session_open_; };
  if (!mu_.AwaitWithTimeout(absl::Condition(&ended), absl::Seconds(10))) {
    spdlog::warn("draining: the coordinator did not end the stream; cancelling it");
  }
  stopping_ = true;
  if (context_ != nullptr) context_->TryCancel();
}

void CoordinatorSession::Stop() {
  absl::MutexLock lock(&mu_);
  stopping_ = true;
  if (context_ != nullptr) context_->TryCancel();
}

int64_t CoordinatorSession::registrations() const {
  absl::MutexLock lock(&mu_);
  return registrations_;
}

int64_t CoordinatorSession::JitteredMs(int64_t ms) {
  std::uniform_real_distribution<double> factor(0.8, 1.2);
  return std::max<int64_t>(1, static_cast<int64_t>(static_cast<double>(ms) * factor(jitter_rng_)));
}

void CoordinatorSession::Run() {
  int64_t backoff_ms = options_.initial_backoff_ms;
  int64_t failures = 0;  // consecutive sessions that did not register
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      if (stopping_) break;
    }
    const SessionEnd end = RunSession();
    {
      absl::MutexLock lock(&mu_);
      if (stopping_ || draining_) break;
    }
    if (end.registered) {
      backoff_ms = options_.initial_backoff_ms;
      failures = 0;
    } else {
      ++failures;
    }
    const int64_t wait_ms = JitteredMs(backoff_ms);
    // Say so on the first failure and every tenth after it; the rest go to debug.
    const auto level =
        end.registered || failures % 10 == 1 ? spdlog::level::warn : spdlog::level::debug;
    spdlog::log(level, "{} coordinator {}: {}; reconnecting in {} ms{}",
                end.registered ? "lost" : "cannot register with", options_.coordinator,
                end.status.ToString(), wait_ms,
                failures > 1 ? absl::StrCat(" (attempt ", failures + 1, ")") : std::string());
    backoff_ms = std::min(options_.max_backoff_ms, backoff_ms * 2);
    absl::MutexLock lock(&mu_);
    mu_.AwaitWithTimeout(absl::Condition(&stopping_), absl::Milliseconds(wait_ms));
  }
  runner_->CancelAll();
  spdlog::info("worker {} stopped", options_.worker_id);
}

bool CoordinatorSession::SessionOpen(uint64_t generation) const {
  return session_open_ && generation_ == generation;
}

CoordinatorSession::SessionEnd CoordinatorSession::RunSession() {
  grpc::ClientContext context;
  uint64_t generation;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return {false, absl::CancelledError("stopping")};
    generation = ++generation_;
    session_open_ = true;
    writes_done_ = false;
    registered_ = false;
    outbox_.clear();
    context_ = &context;
  }
  std::unique_ptr<v1::WorkerGateway::Stub> stub = v1::WorkerGateway::NewStub(channel_);
  Stream stream(stub->Connect(&context));

  v1::WorkerMessage hello;
  v1::RegisterWorker* reg = hello.mutable_register_();
  reg->set_worker_id(options_.worker_id);
  reg->set_slots(runner_->slots());
  reg->set_threads(options_.threads);
  reg->set_version(options_.version);
  reg->set_protocol_version(kWorkerProtocolVersion);
  // When this write fails the call is over, and the first Read says so.
  stream.Write(hello);

  std::thread writer([&] { WriterLoop(&stream, &context, generation); });
  bool protocol_ok = true;
  v1::CoordinatorMessage message;
  while (protocol_ok && stream.Read(&message)) protocol_ok = Handle(message, generation);
  bool registered;
  {
    absl::MutexLock lock(&mu_);
    session_open_ = false;
    registered = registered_;
    registered_ = false;
    outbox_.clear();
    context_ = nullptr;
  }
  if (!protocol_ok) context.TryCancel();  // otherwise the call is already over
  writer.join();
  absl::Status status = FromGrpcStatus(stream.Finish());
  if (!protocol_ok) status = absl::InternalError("protocol violation by the coordinator");
  if (status.ok()) status = absl::UnavailableError("the coordinator ended the session");

  if (registered && options_.on_registration_change) options_.on_registration_change(false);
  // The coordinator re-runs a lost session's jobs elsewhere: stop ours.
  runner_->CancelAll();
  if (!runner_->WaitIdle(absl::Seconds(30))) {
    spdlog::warn("jobs of the lost session are still winding down");
  }
  return {registered, status};
}

bool CoordinatorSession::Handle(const v1::CoordinatorMessage& message, uint64_t generation) {
  switch (message.kind_case()) {
    case v1::CoordinatorMessage::kRegistered: {
      {
        absl::MutexLock lock(&mu_);
        if (registered_) {
          spdlog::warn("coordinator {} sent Registered twice; ignored", options_.coordinator);
          return true;
        }
        registered_ = true;
        ++registrations_;
        const int64_t interval = message.registered().heartbeat_interval_ms();
        heartbeat_interval_ms_ = interval > 0 ? interval : options_.default_heartbeat_interval_ms;
      }
      spdlog::info("worker {} registered with coordinator {} (version {}, heartbeat {} ms)",
                   options_.worker_id, options_.coordinator,
                   message.registered().coordinator_version(),
                   message.registered().heartbeat_interval_ms());
      if (options_.on_registration_change) options_.on_registration_change(true);
      return true;
    }
    case v1::CoordinatorMessage::kJob: {
      {
        absl::MutexLock lock(&mu_);
        if (!registered_) {
          spdlog::error("coordinator {} sent a job before Registered", options_.coordinator);
          return false;
        }
      }
      HandleAssignment(message.job(), generation);
      return true;
    }
    case v1::CoordinatorMessage::kCancel: {
      const bool found = runner_->Cancel(message.cancel().job_id());
      spdlog::info("job {}: cancel requested{}", message.cancel().job_id(),
                   found ? "" : " (not running here; ignored)");
      return true;
    }
    case v1::CoordinatorMessage::KIND_NOT_SET:
      spdlog::warn("coordinator {} sent an empty message; ignored", options_.coordinator);
      return true;
  }
  return true;
}

void CoordinatorSession::HandleAssignment(const v1::JobAssignment& assignment,
                                          uint64_t generation) {
  auto fail = [&](const absl::Status& status) {
    JobOutcome outcome;
    outcome.batch = status;
    Enqueue(generation, JobOutcomeMessages(assignment.job_id(), outcome));
  };
  bool draining;
  {
    absl::MutexLock lock(&mu_);
    draining = draining_;
  }
  if (draining) {  // assigned before the coordinator saw Draining
    fail(absl::UnavailableError(absl::StrCat("worker ", options_.worker_id, " is draining")));
    return;
  }
  absl::StatusOr<JobSpec> spec = DecodeJobAssignment(assignment);
  if (!spec.ok()) {
    spdlog::warn("job {} (request {}): bad assignment: {}", assignment.job_id(),
                 assignment.request_id(), std::string(spec.status().message()));
    fail(spec.status());
    return;
  }
  spdlog::info("job {} (request {}): assigned, model {}, job index {}", spec->job_id,
               spec->request_id, spec->model, spec->job_index);
  absl::Status submitted = runner_->Submit(
      *std::move(spec), [this, generation](const JobSpec& done, JobOutcome outcome) {
        OnJobDone(generation, done.job_id, std::move(outcome));
      });
  if (submitted.code() == absl::StatusCode::kAlreadyExists) {
    spdlog::warn("job {}: assigned twice; the second assignment is ignored", assignment.job_id());
  } else if (!submitted.ok()) {
    spdlog::warn("job {}: not accepted: {}", assignment.job_id(), std::string(submitted.message()));
    fail(submitted);
  }
}

void CoordinatorSession::OnJobDone(uint64_t generation, const std::string& job_id,
                                   JobOutcome outcome) {
  Enqueue(generation, JobOutcomeMessages(job_id, outcome));
}

void CoordinatorSession::Enqueue(uint64_t generation, std::vector<v1::WorkerMessage> messages) {
  absl::MutexLock lock(&mu_);
  if (!SessionOpen(generation)) return;  // the session ended: the coordinator re-runs the job
  for (v1::WorkerMessage& m : messages) outbox_.push_back(std::move(m));
}

void CoordinatorSession::WriterLoop(Stream* stream, grpc::ClientContext* context,
                                    uint64_t generation) {
  const absl::Time register_deadline =
      absl::Now() + absl::Milliseconds(options_.register_timeout_ms);
  absl::Time next_heartbeat = absl::InfiniteFuture();
  int64_t sequence = 0;
  while (true) {
    v1::WorkerMessage message;
    {
      absl::MutexLock lock(&mu_);
      if (registered_ && next_heartbeat == absl::InfiniteFuture()) {
        next_heartbeat = absl::Now() + absl::Milliseconds(heartbeat_interval_ms_);
      }
      // Before Registered only the session's end or the registration deadline matter.
      auto ready = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return !SessionOpen(generation) ||
               (registered_ && (!outbox_.empty() || next_heartbeat == absl::InfiniteFuture() ||
                                (finishing_ && !writes_done_)));
      };
      mu_.AwaitWithDeadline(absl::Condition(&ready),
                            registered_ ? next_heartbeat : register_deadline);
      if (!SessionOpen(generation)) return;
      const absl::Time now = absl::Now();
      if (!registered_) {
        if (now >= register_deadline) {
          spdlog::warn("coordinator {} did not answer the registration within {} ms",
                       options_.coordinator, options_.register_timeout_ms);
          context->TryCancel();
          return;
        }
        continue;
      }
      if (next_heartbeat == absl::InfiniteFuture()) continue;  // just registered: schedule
      if (now >= next_heartbeat) {
        v1::Heartbeat* heartbeat = message.mutable_heartbeat();
        heartbeat->set_sequence(++sequence);
        heartbeat->set_busy_slots(runner_->busy_slots());
        for (const JobRunner::Progress& job : runner_->JobsProgress()) {
          v1::JobProgress* p = heartbeat->add_jobs();
          p->set_job_id(job.job_id);
          p->set_progress(job.progress);
        }
        next_heartbeat = now + absl::Milliseconds(heartbeat_interval_ms_);
      } else if (!outbox_.empty()) {
        message = std::move(outbox_.front());
        outbox_.pop_front();
      } else if (finishing_ && !writes_done_) {
        writes_done_ = true;
      } else {
        continue;
      }
    }
    if (message.kind_case() == v1::WorkerMessage::KIND_NOT_SET) {  // drained: half-close
      spdlog::info("draining: every result sent; closing the stream");
      stream->WritesDone();
      return;
    }
    if (!stream->Write(message)) {
      context->TryCancel();  // the stream is broken: end the reader too
      return;
    }
  }
}

}  // namespace rtdiff
