#include "common/rpc/wire_format.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <algorithm>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace rtdiff {

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

int64_t MaxRowsPerMessage(int64_t obs_dim, int64_t action_dim) {
  constexpr int64_t kTargetBytes = 1 << 20;  // 1 MiB per message
  const int64_t row_bytes = 4 * (2 * obs_dim + action_dim + 1) + 2 + 8;
  return std::max<int64_t>(1, kTargetBytes / std::max<int64_t>(row_bytes, 1));
}

std::vector<v1::TransitionBatch> ToWireBatches(const TransitionBatch& batch, int64_t stream_offset,
                                               int64_t max_rows) {
  const int64_t ds = batch.observations.cols, da = batch.actions.cols;
  std::vector<v1::TransitionBatch> out;
  size_t next_trajectory = 0;
  const int64_t total = batch.size();
  for (int64_t begin = 0; begin < total || (begin == 0 && out.empty()); begin += max_rows) {
    const int64_t end = std::min(total, begin + max_rows);
    const int64_t rows = end - begin;
    v1::TransitionBatch& w = out.emplace_back();
    w.set_first_transition(stream_offset + begin);
    w.set_rows(rows);
    w.set_obs_dim(ds);
    w.set_action_dim(da);
    w.mutable_observations()->Add(batch.observations.row(begin),
                                  batch.observations.row(begin) + rows * ds);
    if (da > 0)
      w.mutable_actions()->Add(batch.actions.row(begin), batch.actions.row(begin) + rows * da);
    w.mutable_rewards()->Add(batch.rewards.begin() + begin, batch.rewards.begin() + end);
    w.mutable_next_observations()->Add(batch.next_observations.row(begin),
                                       batch.next_observations.row(begin) + rows * ds);
    w.set_terminals(std::string(batch.terminals.begin() + begin, batch.terminals.begin() + end));
    w.set_timeouts(std::string(batch.timeouts.begin() + begin, batch.timeouts.begin() + end));
    // Trajectories starting in [begin, end); zero-length ones go with the batch at their offset
    // (the final batch takes every remaining one).
    while (next_trajectory < batch.trajectories.size()) {
      const TrajectoryRecord& t = batch.trajectories[next_trajectory];
      const bool last_batch = end >= total;
      if (!last_batch && t.first_transition >= end) break;
      v1::Trajectory* wt = w.add_trajectories();
      wt->set_job(t.job);
      wt->set_job_seed(t.job_seed);
      wt->set_state_index(t.state_index);
      wt->set_noise_index(t.noise_index);
      wt->set_length(t.length);
      wt->set_first_transition(stream_offset + t.first_transition);
      wt->set_cut_distance(t.cut_distance);
      ++next_trajectory;
    }
    if (total == 0) break;
  }
  return out;
}

absl::Status AppendWireBatch(const v1::TransitionBatch& w, int64_t stream_offset,
                             TransitionBatch* batch) {
  const int64_t rows = w.rows(), ds = w.obs_dim(), da = w.action_dim();
  if (batch->observations.cols == 0 && batch->size() == 0) {
    *batch = TransitionBatch::Empty(ds, da);
  }
  auto bad = [&](const char* field, int64_t got, int64_t want) {
    return absl::InvalidArgumentError(
        absl::StrCat("TransitionBatch.", field, " has ", got, " values, expected ", want));
  };
  if (rows < 0) return absl::InvalidArgumentError("TransitionBatch.rows is negative");
  if (ds != batch->observations.cols || da != batch->actions.cols) {
    return absl::InvalidArgumentError(
        absl::StrCat("TransitionBatch dims (", ds, ", ", da, ") disagree with the stream's (",
                     batch->observations.cols, ", ", batch->actions.cols, ")"));
  }
  if (w.observations_size() != rows * ds)
    return bad("observations", w.observations_size(), rows * ds);
  if (w.actions_size() != rows * da) return bad("actions", w.actions_size(), rows * da);
  if (w.rewards_size() != rows) return bad("rewards", w.rewards_size(), rows);
  if (w.next_observations_size() != rows * ds) {
    return bad("next_observations", w.next_observations_size(), rows * ds);
  }
  if (static_cast<int64_t>(w.terminals().size()) != rows)
    return bad("terminals", w.terminals().size(), rows);
  if (static_cast<int64_t>(w.timeouts().size()) != rows)
    return bad("timeouts", w.timeouts().size(), rows);
  const int64_t expected_first = stream_offset + batch->size();
  if (w.first_transition() != expected_first) {
    return absl::InvalidArgumentError(absl::StrCat("TransitionBatch.first_transition is ",
                                                   w.first_transition(), ", expected ",
                                                   expected_first));
  }
  auto append = [](FloatMatrix& m, const float* data, int64_t n_rows) {
    m.data.insert(m.data.end(), data, data + n_rows * m.cols);
    m.rows += n_rows;
  };
  append(batch->observations, w.observations().data(), rows);
  append(batch->actions, w.actions().data(), rows);
  append(batch->next_observations, w.next_observations().data(), rows);
  batch->rewards.insert(batch->rewards.end(), w.rewards().begin(), w.rewards().end());
  batch->terminals.insert(batch->terminals.end(), w.terminals().begin(), w.terminals().end());
  batch->timeouts.insert(batch->timeouts.end(), w.timeouts().begin(), w.timeouts().end());
  for (const v1::Trajectory& wt : w.trajectories()) {
    TrajectoryRecord t;
    t.job = wt.job();
    t.job_seed = wt.job_seed();
    t.state_index = wt.state_index();
    t.noise_index = wt.noise_index();
    t.length = wt.length();
    t.first_transition = wt.first_transition() - stream_offset;
    t.cut_distance = wt.cut_distance();
    batch->trajectories.push_back(t);
  }
  return absl::OkStatus();
}

namespace {

// The field of rtdiff.v1.SynthesisOptions that carries an option: the one of the row's name
// (WireFormatTest checks that every row has one, of the row's type).
const google::protobuf::FieldDescriptor* WireField(const char* name) {
  return v1::SynthesisOptions::descriptor()->FindFieldByName(name);
}

v1::RewardSource ToWire(RewardSource source) {
  return source == RewardSource::kEnv ? v1::REWARD_SOURCE_ENV : v1::REWARD_SOURCE_MODEL;
}

// Reads the fields that are set; the others keep their defaults.
struct FromWire {
  const v1::SynthesisOptions& w;
  const google::protobuf::Reflection& r = *w.GetReflection();

  void operator()(const NumberOption<int64_t>& row, int64_t& v) {
    if (const auto* f = WireField(row.name); r.HasField(w, f)) v = r.GetInt64(w, f);
  }
  void operator()(const NumberOption<double>& row, double& v) {
    if (const auto* f = WireField(row.name); r.HasField(w, f)) v = r.GetDouble(w, f);
  }
  void operator()(const SwitchOption& row, bool& v) {
    if (const auto* f = WireField(row.name); r.HasField(w, f)) v = r.GetBool(w, f);
  }
  void operator()(const RewardSourceOption& row, RewardSource& v) {
    if (const auto* f = WireField(row.name); r.HasField(w, f)) {
      // UNSPECIFIED and values from a newer client mean the default, as an unset field does.
      v = r.GetEnumValue(w, f) == v1::REWARD_SOURCE_ENV ? RewardSource::kEnv : row.default_value;
    }
  }
};

// Sets every field, so the receiver sees the values and not its own defaults.
struct ToWireFields {
  v1::SynthesisOptions* w;
  const google::protobuf::Reflection& r = *w->GetReflection();

  void operator()(const NumberOption<int64_t>& row, int64_t v) {
    r.SetInt64(w, WireField(row.name), v);
  }
  void operator()(const NumberOption<double>& row, double v) {
    r.SetDouble(w, WireField(row.name), v);
  }
  void operator()(const SwitchOption& row, bool v) { r.SetBool(w, WireField(row.name), v); }
  void operator()(const RewardSourceOption& row, RewardSource v) {
    r.SetEnumValue(w, WireField(row.name), ToWire(v));
  }
};

}  // namespace

SynthesisOptions FromWireOptions(const v1::SynthesisOptions& w) {
  SynthesisOptions o;
  VisitSynthesisOptions(o, FromWire{w});
  return o;
}

v1::SynthesisOptions ToWireOptions(const SynthesisOptions& o) {
  v1::SynthesisOptions w;
  VisitSynthesisOptions(o, ToWireFields{&w});
  return w;
}

}  // namespace rtdiff
