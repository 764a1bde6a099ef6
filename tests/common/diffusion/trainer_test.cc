// TrainDiffusionModel's contract on tiny networks and datasets (that it learns is
// diffusion_learning_test's): the options it refuses, the summary and loss log it returns, the
// seed that fixes the result, progress and the stop flag, the EMA warm-up.
#include "common/diffusion/trainer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <vector>

namespace rtdiff {
namespace {

// Two episodes of 30 and 12 steps of a point moving along the first state axis, and one of 3
// steps (shorter than horizon + 1 for horizon 4, so it is skipped).
Dataset LineDataset() {
  const int64_t rows = 45;
  Dataset d;
  d.observations = FloatMatrix(rows, 2);
  d.actions = FloatMatrix(rows, 1);
  d.rewards.assign(rows, 0);
  d.terminals.assign(rows, 0);
  d.timeouts.assign(rows, 0);
  for (int64_t t = 0; t < rows; ++t) {
    d.observations.at(t, 0) = 0.1f * static_cast<float>(t);
    d.observations.at(t, 1) = 1.0f;
    d.actions.at(t, 0) = 0.5f;
    d.rewards[t] = t % 7 == 0 ? 1.0f : 0.0f;
  }
  d.timeouts[29] = 1;
  d.terminals[41] = 1;
  d.timeouts[44] = 1;
  return d;
}

TrainOptions Tiny() {
  TrainOptions options;
  options.env_name = "line";
  options.horizon = 4;
  options.net.width = 16;
  options.net.depth = 1;
  options.edm.sampling_steps = 4;
  options.steps = 40;
  options.batch = 8;
  options.seed = 5;
  options.loss_log_every = 10;
  return options;
}

FloatMatrix SampleOf(const DiffusionModel& model) {
  FloatMatrix conditions(3, 2);
  for (size_t i = 0; i < conditions.data.size(); ++i) conditions.data[i] = 0.2f * i;
  DiffusionModel::SampleOptions options;
  options.seed = 1;
  return model.Sample(conditions, options).value();
}

TEST(TrainerTest, SummaryRecordsTheRunAndTheLossLogHasOneRecordPerInterval) {
  TrainOptions options = Tiny();
  std::vector<int64_t> progress_steps;
  options.progress_every = 15;
  options.progress = [&](int64_t step, int64_t steps, double loss) {
    progress_steps.push_back(step);
    EXPECT_EQ(steps, 40);
    EXPECT_TRUE(std::isfinite(loss));
  };
  auto r = TrainDiffusionModel(LineDataset(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  const TrainSummary& s = r->summary;
  EXPECT_EQ(s.steps_requested, 40);
  EXPECT_EQ(s.steps_done, 40);
  EXPECT_FALSE(s.partial);
  EXPECT_EQ(s.batch, 8);
  EXPECT_EQ(s.lr, 3e-4);
  EXPECT_EQ(s.seed, 5u);
  // Windows: one per step with `horizon` steps after it inside its episode: 30-4 + 12-4.
  EXPECT_EQ(s.windows, 26 + 8);
  EXPECT_EQ(s.episodes_used, 2);
  EXPECT_EQ(s.episodes_skipped, 1);
  // loss_log_every is 10, but steps/10 = 4 is smaller: a record every 4 steps.
  ASSERT_EQ(s.loss_log.size(), 10u);
  for (size_t i = 0; i < s.loss_log.size(); ++i) {
    EXPECT_EQ(s.loss_log[i].step, 4 * static_cast<int64_t>(i + 1));
    EXPECT_TRUE(std::isfinite(s.loss_log[i].loss));
  }
  EXPECT_EQ(s.first_loss, s.loss_log.front().loss);
  EXPECT_EQ(s.final_loss, s.loss_log.back().loss);
  EXPECT_GT(s.loss_log.front().lr, s.loss_log.back().lr);         // cosine decay
  EXPECT_EQ(progress_steps, (std::vector<int64_t>{15, 30, 40}));  // and after the last step
  EXPECT_EQ(r->model->spec().env_name, "line");
  EXPECT_EQ(r->model->spec().layout.horizon, 4);
}

TEST(TrainerTest, TheSeedFixesTheTrainedWeights) {
  const Dataset d = LineDataset();
  TrainOptions options = Tiny();
  const FloatMatrix a = SampleOf(*TrainDiffusionModel(d, options).value().model);
  const FloatMatrix b = SampleOf(*TrainDiffusionModel(d, options).value().model);
  EXPECT_EQ(std::memcmp(a.data.data(), b.data.data(), sizeof(float) * a.data.size()), 0);
  options.seed = 6;
  const FloatMatrix c = SampleOf(*TrainDiffusionModel(d, options).value().model);
  EXPECT_NE(std::memcmp(a.data.data(), c.data.data(), sizeof(float) * a.data.size()), 0);
}

TEST(TrainerTest, TransitionDirectionIgnoresTheHorizonAndUsesEveryTransition) {
  TrainOptions options = Tiny();
  options.direction = Direction::kTransition;
  options.horizon = 0;
  auto r = TrainDiffusionModel(LineDataset(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->model->spec().layout.cond_dim(), 0);
  EXPECT_GT(r->summary.windows, 34);
}

TEST(TrainerTest, RejectsBadOptionsNamingThem) {
  const Dataset d = LineDataset();
  TrainOptions options = Tiny();
  options.batch = 100;  // > 34 windows
  auto r = TrainDiffusionModel(d, options);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("batch 100 is larger than the dataset's 34"),
            std::string::npos)
      << r.status();
  options = Tiny();
  options.net.width = 0;
  r = TrainDiffusionModel(d, options);
  EXPECT_NE(r.status().message().find("width"), std::string::npos) << r.status();
  options = Tiny();
  options.horizon = 30;  // the longest episode has 30 steps, a window needs 31
  r = TrainDiffusionModel(d, options);
  EXPECT_NE(r.status().message().find("horizon 30"), std::string::npos) << r.status();
  options = Tiny();
  options.steps = 0;
  r = TrainDiffusionModel(d, options);
  EXPECT_NE(r.status().message().find("steps"), std::string::npos) << r.status();
  options = Tiny();
  options.lr = 0;
  r = TrainDiffusionModel(d, options);
  EXPECT_NE(r.status().message().find("lr"), std::string::npos) << r.status();
}

TEST(TrainerTest, StopFlagEndsTrainingEarlyAndMarksItPartial) {
  std::atomic<bool> stop{false};
  TrainOptions options = Tiny();
  options.steps = 1000;
  options.stop = &stop;
  options.progress_every = 1;
  options.progress = [&stop](int64_t step, int64_t, double) {
    if (step == 5) stop.store(true);
  };
  auto r = TrainDiffusionModel(LineDataset(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->summary.partial);
  EXPECT_EQ(r->summary.steps_done, 6);
  EXPECT_EQ(r->summary.steps_requested, 1000);
}

TEST(TrainerTest, EmaWarmsUpLikeEmaPytorch) {
  EXPECT_EQ(EmaDecayAt(1, 0.995), 0.0);
  EXPECT_EQ(EmaDecayAt(101, 0.995), 0.0);
  EXPECT_NEAR(EmaDecayAt(102, 0.995), 1 - std::pow(2.0, -2.0 / 3), 1e-12);
  EXPECT_EQ(EmaDecayAt(100000, 0.995), 0.995);
}

}  // namespace
}  // namespace rtdiff
