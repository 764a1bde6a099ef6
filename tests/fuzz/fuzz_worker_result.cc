// A worker's result chunks, as a malicious worker could send them, against a scheduler with one
// request and the job assigned to that worker: a malformed result re-queues the job and closes
// the worker's stream; nothing crashes, nothing past the job's bounds is buffered.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "rtdiff/v1/worker.pb.h"
#include "server/job_scheduler.h"

namespace {

class NullChannel : public rtdiff::server::WorkerChannel {
 public:
  void Send(rtdiff::v1::CoordinatorMessage) override {}
  void Close(const absl::Status&) override {}
};
class NullObserver : public rtdiff::server::RequestObserver {
 public:
  void OnOutputReady() override {}
};

}  // namespace

// The input is a sequence of chunks, each prefixed by a 2-byte little-endian length.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rtdiff::server::JobSchedulerOptions options;
  options.request_id_prefix = "r";
  auto scheduler = rtdiff::server::JobScheduler::Create(options);
  if (!scheduler.ok()) __builtin_trap();
  auto& s = **scheduler;
  s.AddWorker(1, "fuzz", 1, std::make_shared<NullChannel>());
  rtdiff::server::RequestSpec spec;
  spec.model = "m@1";
  spec.checkpoint_digest = "d";
  spec.obs_dim = 2;
  spec.action_dim = 1;
  spec.max_trajectory_length = 3;
  spec.num_transitions = 20;
  spec.options.set_states_per_job(2);
  spec.options.set_noises_per_state(2);
  spec.options.set_sampling_steps(1);
  spec.options.set_ood_truncation(false);
  spec.options.set_dis_m(1.5);
  spec.options.set_noise_control(false);
  auto observer = std::make_shared<NullObserver>();
  absl::StatusOr<std::string> id = s.AddRequest(spec, observer);
  if (!id.ok()) __builtin_trap();
  size_t at = 0;
  while (at + 2 <= size) {
    const size_t n = data[at] | (static_cast<size_t>(data[at + 1]) << 8);
    at += 2;
    if (n > size - at) break;
    rtdiff::v1::JobResultChunk chunk;
    if (chunk.ParseFromArray(data + at, static_cast<int>(n))) {
      chunk.set_job_id(*id + "/0/1");  // the live attempt
      s.OnResult(1, chunk);
    }
    at += n;
  }
  for (int i = 0; i < 8; ++i) {
    if (s.TakeOutput(*id).kind == rtdiff::server::RequestOutput::Kind::kNothing) break;
  }
  s.CancelRequest(*id);
  return 0;
}
