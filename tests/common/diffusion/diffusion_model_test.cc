// DiffusionModel's contract on an untrained model (what it learns is diffusion_learning_test's):
// the spec and inputs it refuses, the in-painted column 0, seeds and initial noises, cancellation
// and progress, concurrent sampling, and the weights' save/load round trip.
#include "common/diffusion/diffusion_model.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "tests/support/model_fixtures.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kObsDim = 4, kActionDim = 2, kHorizon = 3;

ModelSpec Spec(Direction direction = Direction::kReverse, int64_t width = 32) {
  ModelSpec spec;
  spec.env_name = "maze2d-umaze";
  spec.layout = {direction, kObsDim, kActionDim,
                 direction == Direction::kTransition ? 0 : kHorizon};
  spec.net.width = width;
  spec.net.depth = 2;
  spec.edm.sampling_steps = 6;
  return spec;
}

std::unique_ptr<DiffusionModel> Model(const ModelSpec& spec, uint64_t init_seed = 3) {
  auto model = DiffusionModel::Create(spec, testing::Maze2dNormalizerStats(), init_seed);
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? std::move(model).value() : nullptr;
}

FloatMatrix Conditions(int64_t rows) {
  FloatMatrix c(rows, kObsDim);
  for (size_t i = 0; i < c.data.size(); ++i) c.data[i] = 0.37f * static_cast<float>(i) - 1.9f;
  return c;
}

absl::StatusOr<FloatMatrix> Sample(const DiffusionModel& model, const FloatMatrix& conditions,
                                   uint64_t seed) {
  DiffusionModel::SampleOptions options;
  options.seed = seed;
  return model.Sample(conditions, options);
}

bool BitEqual(const FloatMatrix& a, const FloatMatrix& b) {
  return a.rows == b.rows && a.cols == b.cols &&
         std::memcmp(a.data.data(), b.data.data(), sizeof(float) * a.data.size()) == 0;
}

TEST(DiffusionModelTest, CreateRefusesAnInconsistentSpecOrStatisticsNamingTheField) {
  ModelSpec spec = Spec();
  spec.net.width = 0;
  auto model = DiffusionModel::Create(spec, testing::Maze2dNormalizerStats(), 0);
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(model.status().message().find("width"), absl::string_view::npos) << model.status();

  spec = Spec(Direction::kTransition);
  spec.layout.horizon = 4;
  model = DiffusionModel::Create(spec, testing::Maze2dNormalizerStats(), 0);
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(model.status().message().find("horizon"), absl::string_view::npos) << model.status();

  NormalizerStats stats = testing::Maze2dNormalizerStats();
  stats.obs_std.pop_back();  // 3 statistics for 4 state dimensions
  model = DiffusionModel::Create(Spec(), stats, 0);
  EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument) << model.status();
}

TEST(DiffusionModelTest, SampleRefusesBadInputsWithoutRunningTheNetwork) {
  const std::unique_ptr<DiffusionModel> model = Model(Spec());
  ASSERT_NE(model, nullptr);
  auto r = Sample(*model, FloatMatrix(2, kObsDim + 1), 0);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("5 columns, expected 4"), absl::string_view::npos)
      << r.status();
  EXPECT_EQ(Sample(*model, FloatMatrix(0, kObsDim), 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  FloatMatrix nan = Conditions(2);
  nan.at(1, 2) = std::numeric_limits<float>::quiet_NaN();
  r = Sample(*model, nan, 0);
  EXPECT_NE(r.status().message().find("non-finite"), absl::string_view::npos) << r.status();
  FloatMatrix noise = model->DrawInitialNoise(3, 0);  // 3 rows for 2 conditions
  DiffusionModel::SampleOptions options;
  options.initial_noise = &noise;
  r = model->Sample(Conditions(2), options);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("initial noise is [3, "), absl::string_view::npos)
      << r.status();
}

TEST(DiffusionModelTest, ColumnZeroIsTheConditionBitForBitInBothTrajectoryDirections) {
  for (Direction direction : {Direction::kReverse, Direction::kForward}) {
    const std::unique_ptr<DiffusionModel> model = Model(Spec(direction));
    ASSERT_NE(model, nullptr);
    const FloatMatrix conditions = Conditions(5);
    auto samples = Sample(*model, conditions, 9);
    ASSERT_TRUE(samples.ok()) << samples.status();
    ASSERT_EQ(samples->rows, 5);
    ASSERT_EQ(samples->cols, model->spec().layout.sample_dim());
    for (int64_t r = 0; r < 5; ++r) {
      EXPECT_EQ(std::memcmp(&samples->at(r, 0), conditions.data.data() + r * kObsDim,
                            sizeof(float) * kObsDim),
                0)
          << "row " << r;
      for (int64_t c = 0; c < samples->cols; ++c) EXPECT_TRUE(std::isfinite(samples->at(r, c)));
    }
  }
}

TEST(DiffusionModelTest, TheSeedFixesTheOutputAndItsNoiseIsDrawInitialNoise) {
  const std::unique_ptr<DiffusionModel> model = Model(Spec());
  ASSERT_NE(model, nullptr);
  const FloatMatrix conditions = Conditions(4);
  const FloatMatrix a = Sample(*model, conditions, 21).value();
  EXPECT_TRUE(BitEqual(a, Sample(*model, conditions, 21).value()));
  EXPECT_FALSE(BitEqual(a, Sample(*model, conditions, 22).value()));

  // Passing the seed's own initial noise changes nothing (the churn noise still follows the seed).
  const FloatMatrix noise = model->DrawInitialNoise(4, 21);
  DiffusionModel::SampleOptions options;
  options.seed = 21;
  options.initial_noise = &noise;
  EXPECT_TRUE(BitEqual(a, model->Sample(conditions, options).value()));
  // A different initial noise moves the trajectory columns.
  const FloatMatrix other = model->DrawInitialNoise(4, 99);
  options.initial_noise = &other;
  EXPECT_FALSE(BitEqual(a, model->Sample(conditions, options).value()));
}

TEST(DiffusionModelTest, ConcurrentSamplesEqualSerialOnes) {
  const std::unique_ptr<DiffusionModel> model = Model(Spec());
  ASSERT_NE(model, nullptr);
  const FloatMatrix conditions = Conditions(6);
  const FloatMatrix serial1 = Sample(*model, conditions, 1).value();
  const FloatMatrix serial2 = Sample(*model, conditions, 2).value();
  absl::StatusOr<FloatMatrix> parallel1, parallel2;
  std::thread t1([&] { parallel1 = Sample(*model, conditions, 1); });
  std::thread t2([&] { parallel2 = Sample(*model, conditions, 2); });
  t1.join();
  t2.join();
  ASSERT_TRUE(parallel1.ok() && parallel2.ok());
  EXPECT_TRUE(BitEqual(serial1, *parallel1));
  EXPECT_TRUE(BitEqual(serial2, *parallel2));
}

TEST(DiffusionModelTest, ProgressCountsEveryStepAndCancelStopsBeforeTheNext) {
  const std::unique_ptr<DiffusionModel> model = Model(Spec());
  ASSERT_NE(model, nullptr);
  std::vector<std::pair<int64_t, int64_t>> steps;
  DiffusionModel::SampleOptions options;
  options.steps = 4;  // overrides the spec's 6
  options.on_step = [&steps](int64_t done, int64_t total) { steps.emplace_back(done, total); };
  ASSERT_TRUE(model->Sample(Conditions(2), options).ok());
  EXPECT_EQ(steps, (std::vector<std::pair<int64_t, int64_t>>{{1, 4}, {2, 4}, {3, 4}, {4, 4}}));

  std::atomic<bool> cancel{false};
  steps.clear();
  options.steps = 0;  // the spec's
  options.cancel = &cancel;
  options.on_step = [&](int64_t done, int64_t total) {
    steps.emplace_back(done, total);
    if (done == 2) cancel = true;
  };
  auto r = model->Sample(Conditions(2), options);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled);
  EXPECT_NE(r.status().message().find("step 2 of 6"), absl::string_view::npos) << r.status();
  EXPECT_EQ(steps.size(), 2u);
}

TEST(DiffusionModelTest, UnconditionalTransitionModelTakesNoConditionColumns) {
  const std::unique_ptr<DiffusionModel> model = Model(Spec(Direction::kTransition));
  ASSERT_NE(model, nullptr);
  auto samples = Sample(*model, FloatMatrix(3, 0), 5);
  ASSERT_TRUE(samples.ok()) << samples.status();
  EXPECT_EQ(samples->rows, 3);
  EXPECT_EQ(samples->cols, model->spec().layout.sample_dim());
  EXPECT_EQ(Sample(*model, Conditions(3), 5).status().code(), absl::StatusCode::kInvalidArgument);
}

class DiffusionModelWeightsTest : public ::testing::Test {
 protected:
  testing::ScratchDir scratch_{"diffusion_model_test"};
  const fs::path dir_ = scratch_.path();
};

TEST_F(DiffusionModelWeightsTest, LoadedWeightsSampleBitIdentically) {
  const std::unique_ptr<DiffusionModel> trained = Model(Spec(), /*init_seed=*/3);
  const std::unique_ptr<DiffusionModel> fresh = Model(Spec(), /*init_seed=*/4);
  ASSERT_TRUE(trained && fresh);
  const FloatMatrix conditions = Conditions(4);
  const FloatMatrix want = Sample(*trained, conditions, 8).value();
  ASSERT_FALSE(BitEqual(want, Sample(*fresh, conditions, 8).value()));
  const std::string path = (dir_ / "weights.pt").string();
  ASSERT_TRUE(trained->SaveWeights(path).ok());
  const absl::Status loaded = fresh->LoadWeights(path);
  ASSERT_TRUE(loaded.ok()) << loaded;
  EXPECT_TRUE(BitEqual(want, Sample(*fresh, conditions, 8).value()));
  EXPECT_EQ(fresh->num_parameters(), trained->num_parameters());
}

TEST_F(DiffusionModelWeightsTest, WeightsOfAnotherShapeOrNoFileAreRefusedNamingThePath) {
  const std::unique_ptr<DiffusionModel> wide = Model(Spec(Direction::kReverse, /*width=*/64));
  const std::unique_ptr<DiffusionModel> narrow = Model(Spec(Direction::kReverse, /*width=*/32));
  ASSERT_TRUE(wide && narrow);
  EXPECT_GT(wide->num_parameters(), narrow->num_parameters());
  const std::string path = (dir_ / "wide.pt").string();
  ASSERT_TRUE(wide->SaveWeights(path).ok());
  absl::Status status = narrow->LoadWeights(path);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find(path), absl::string_view::npos) << status;
  EXPECT_NE(status.message().find("has shape"), absl::string_view::npos) << status;

  const std::string missing = (dir_ / "missing.pt").string();
  status = narrow->LoadWeights(missing);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find(missing), absl::string_view::npos) << status;
  EXPECT_FALSE(narrow->SaveWeights((dir_ / "no" / "such" / "dir.pt").string()).ok());
}

}  // namespace
}  // namespace rtdiff
