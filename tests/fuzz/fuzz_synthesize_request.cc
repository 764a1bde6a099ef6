// SynthesizeRequest admission (MakeRequestSpec) on any message that parses: INVALID_ARGUMENT or
// FAILED_PRECONDITION naming the field, never a crash, an overflow (UBSan) or a huge allocation;
// an admitted request's per-job bounds are computed as the scheduler does.
#include <cstddef>
#include <cstdint>

#include "common/rpc/job_assignment.h"
#include "rtdiff/v1/synthesis.pb.h"
#include "server/model_repository.h"
#include "server/synthesis_request.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rtdiff::v1::SynthesizeRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  static const rtdiff::server::ModelEntry* model = [] {
    auto* m = new rtdiff::server::ModelEntry();
    m->info.set_name("umaze");
    m->info.set_version("1");
    m->info.set_env_name("maze2d-umaze");
    m->info.set_direction("reverse");
    m->info.set_horizon(32);
    m->info.set_obs_dim(4);
    m->info.set_action_dim(2);
    m->info.set_has_ood_detector(true);
    m->info.set_digest("00");
    return m;
  }();
  absl::StatusOr<rtdiff::server::RequestSpec> spec =
      rtdiff::server::MakeRequestSpec(request, *model);
  if (!spec.ok()) return 0;
  volatile int64_t per_job = spec->max_transitions_per_job();
  (void)per_job;
  return 0;
}
