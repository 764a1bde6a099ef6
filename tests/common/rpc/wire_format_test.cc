#include "common/rpc/wire_format.h"

#include <google/protobuf/descriptor.h>
#include <gtest/gtest.h>

#include <cstring>
#include <type_traits>

namespace rtdiff {
namespace {

// A batch of `lengths.size()` trajectories whose every value encodes its row, so a misplaced row
// shows.
TransitionBatch Batch(const std::vector<int64_t>& lengths) {
  int64_t n = 0;
  for (int64_t l : lengths) n += l;
  TransitionBatch b = TransitionBatch::Sized(3, 2, n);
  for (int64_t r = 0; r < n; ++r) {
    for (int c = 0; c < 3; ++c) b.observations.row(r)[c] = static_cast<float>(r + 0.1 * c);
    for (int c = 0; c < 3; ++c) b.next_observations.row(r)[c] = static_cast<float>(-r - 0.1 * c);
    for (int c = 0; c < 2; ++c) b.actions.row(r)[c] = static_cast<float>(r * 0.5 + c);
    b.rewards[static_cast<size_t>(r)] = static_cast<float>(r * 0.25);
    b.terminals[static_cast<size_t>(r)] = r % 5 == 0;
  }
  int64_t first = 0;
  for (size_t t = 0; t < lengths.size(); ++t) {
    b.trajectories.push_back({7, 11, static_cast<int64_t>(t), 1, lengths[t], first, 1.75f});
    first += lengths[t];
    b.timeouts[static_cast<size_t>(first - 1)] = 1;
  }
  return b;
}

bool SameBytes(const FloatMatrix& a, const FloatMatrix& b) {
  return a.rows == b.rows && a.cols == b.cols &&
         std::memcmp(a.data.data(), b.data.data(), sizeof(float) * a.data.size()) == 0;
}

TEST(WireFormatTest, BatchesSplitOnTheWireAndAppendBackBitIdentically) {
  const TransitionBatch original = Batch({5, 1, 7, 3});
  for (int64_t max_rows : {1, 2, 4, 16, 100}) {
    const std::vector<v1::TransitionBatch> wire = ToWireBatches(original, 40, max_rows);
    TransitionBatch back;
    for (const v1::TransitionBatch& w : wire) {
      EXPECT_LE(w.rows(), max_rows);
      ASSERT_TRUE(AppendWireBatch(w, 40, &back).ok()) << "max_rows " << max_rows;
    }
    EXPECT_TRUE(SameBytes(back.observations, original.observations)) << max_rows;
    EXPECT_TRUE(SameBytes(back.actions, original.actions)) << max_rows;
    EXPECT_TRUE(SameBytes(back.next_observations, original.next_observations)) << max_rows;
    EXPECT_EQ(back.rewards, original.rewards);
    EXPECT_EQ(back.terminals, original.terminals);
    EXPECT_EQ(back.timeouts, original.timeouts);
    ASSERT_EQ(back.trajectories.size(), original.trajectories.size());
    for (size_t t = 0; t < back.trajectories.size(); ++t) {
      EXPECT_EQ(back.trajectories[t].first_transition, original.trajectories[t].first_transition);
      EXPECT_EQ(back.trajectories[t].length, original.trajectories[t].length);
      EXPECT_EQ(back.trajectories[t].cut_distance, 1.75f);
    }
  }
}

TEST(WireFormatTest, MalformedWireBatchesAreRefusedNamingTheField) {
  const std::vector<v1::TransitionBatch> wire = ToWireBatches(Batch({4}), 0, 100);
  ASSERT_EQ(wire.size(), 1u);
  auto refused = [](v1::TransitionBatch w, int64_t offset) {
    TransitionBatch b;
    return AppendWireBatch(w, offset, &b);
  };
  v1::TransitionBatch short_rewards = wire[0];
  short_rewards.mutable_rewards()->RemoveLast();
  absl::Status s = refused(short_rewards, 0);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("TransitionBatch.rewards has 3 values, expected 4"), std::string::npos)
      << s;
  s = refused(wire[0], 5);  // rows that do not continue the stream
  EXPECT_NE(s.message().find("first_transition"), std::string::npos) << s;
  v1::TransitionBatch negative = wire[0];
  negative.set_rows(-1);
  EXPECT_EQ(refused(negative, 0).code(), absl::StatusCode::kInvalidArgument);
}

TEST(WireFormatTest, StatusesAndOptionsCrossTheWireUnchanged) {
  const absl::Status s = absl::FailedPreconditionError("model m has no OOD detector");
  const absl::Status back = FromGrpcStatus(ToGrpcStatus(s));
  EXPECT_EQ(back.code(), s.code());
  EXPECT_EQ(back.message(), s.message());
  EXPECT_TRUE(FromGrpcStatus(ToGrpcStatus(absl::OkStatus())).ok());

  SynthesisOptions o;
  o.sampling_steps = 17;
  o.ood_truncation = false;
  o.dis_m = 1.25;
  o.noise_control = false;
  o.noises_per_state = 3;
  o.states_per_job = 5;
  o.rewards = RewardSource::kEnv;
  const SynthesisOptions r = FromWireOptions(ToWireOptions(o));
  EXPECT_EQ(r.sampling_steps, 17);
  EXPECT_FALSE(r.ood_truncation);
  EXPECT_EQ(r.dis_m, 1.25);
  EXPECT_FALSE(r.noise_control);
  EXPECT_EQ(r.noises_per_state, 3);
  EXPECT_EQ(r.states_per_job, 5);
  EXPECT_EQ(r.rewards, RewardSource::kEnv);
  // Unset fields take SynthesisOptions' defaults.
  const SynthesisOptions d = FromWireOptions(v1::SynthesisOptions());
  EXPECT_EQ(d.states_per_job, SynthesisOptions().states_per_job);
  EXPECT_EQ(d.dis_m, SynthesisOptions().dis_m);
}

// FromWireOptions and ToWireOptions convert by the rows' names: every row needs an optional proto
// field of that name and of its type, and the proto no field without a row.
TEST(WireFormatTest, EveryOptionRowHasAnOptionalProtoFieldOfItsTypeAndNoFieldLacksARow) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* d = v1::SynthesisOptions::descriptor();
  int rows = 0;
  const SynthesisOptions o;
  VisitSynthesisOptions(o, [&](const auto& row, const auto& field) {
    ++rows;
    const FieldDescriptor* f = d->FindFieldByName(row.name);
    ASSERT_NE(f, nullptr) << row.name << " has no field in rtdiff.v1.SynthesisOptions";
    EXPECT_TRUE(f->has_presence()) << row.name << " must be `optional` (unset = default)";
    using T = std::decay_t<decltype(field)>;
    FieldDescriptor::CppType want = FieldDescriptor::CPPTYPE_ENUM;
    if constexpr (std::is_same_v<T, int64_t>) want = FieldDescriptor::CPPTYPE_INT64;
    if constexpr (std::is_same_v<T, double>) want = FieldDescriptor::CPPTYPE_DOUBLE;
    if constexpr (std::is_same_v<T, bool>) want = FieldDescriptor::CPPTYPE_BOOL;
    EXPECT_EQ(f->cpp_type(), want) << row.name;
  });
  EXPECT_EQ(rows, d->field_count());
}

}  // namespace
}  // namespace rtdiff
