// Tests that prove the diffusion engine learns: small networks, fixed seeds, each well under a
// minute on 2 cores.
#include <ATen/CPUGeneratorImpl.h>
#include <gtest/gtest.h>

#include <cmath>

#include "common/base/rng.h"
#include "common/base/statistics.h"
#include "common/diffusion/diffusion_model.h"
#include "common/diffusion/edm.h"
#include "common/diffusion/trainer.h"

namespace rtdiff {
namespace {

// A 2-D mixture of three Gaussians, trained and sampled with the EDM loss and Heun sampler:
// per-dimension KS statistic of samples vs held-out data < 0.05.
TEST(DiffusionLearningTest, MixtureOfGaussiansIsReproducedWithKsBelow005) {
  at::set_num_threads(1);
  Rng rng(42);
  const double centres[3][2] = {{-2.0, 0.0}, {2.0, 0.0}, {0.0, 2.5}};
  auto draw = [&](int n) {
    torch::Tensor t = torch::empty({n, 2});
    auto a = t.accessor<float, 2>();
    for (int i = 0; i < n; ++i) {
      const auto& c = centres[rng.UniformInt(3)];
      a[i][0] = static_cast<float>(c[0] + 0.5 * rng.Normal());
      a[i][1] = static_cast<float>(c[1] + 0.5 * rng.Normal());
    }
    return t;
  };
  const torch::Tensor train = draw(20000), held_out = draw(4000);
  // Normalise like the engine does.
  const torch::Tensor mean = train.mean(0), std = train.std(0, false) + 1e-5;
  const torch::Tensor train_n = (train - mean) / std;

  DenoiserConfig net_config;
  net_config.width = 128;
  net_config.depth = 3;
  Denoiser net(2, 0, net_config, 7);
  EdmConfig edm;
  torch::optim::AdamW opt(net->parameters(),
                          torch::optim::AdamWOptions(2e-3).betas({0.9, 0.99}).weight_decay(0));
  at::Generator gen = at::detail::createCPUGenerator(1);
  const int steps = 4000, batch = 512;
  double first = 0, last = 0;
  for (int step = 0; step < steps; ++step) {
    const torch::Tensor idx = torch::randint(train_n.size(0), {batch}, gen);
    for (auto& g : opt.param_groups()) {
      static_cast<torch::optim::AdamWOptions&>(g.options())
          .lr(2e-3 * 0.5 * (1 + std::cos(M_PI * step / steps)));
    }
    opt.zero_grad();
    torch::Tensor loss = EdmLoss(net, edm, train_n.index_select(0, idx), torch::Tensor(), 0, gen);
    loss.backward();
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    opt.step();
    if (step < 100) first += loss.item<double>() / 100;
    if (step >= steps - 100) last += loss.item<double>() / 100;
  }
  EXPECT_LT(last, first);

  at::Generator noise_gen = at::detail::createCPUGenerator(2);
  at::Generator churn_gen = at::detail::createCPUGenerator(3);
  HeunSamplerInputs in;
  in.initial_noise = torch::randn({4000, 2}, noise_gen);
  in.churn_generator = &churn_gen;
  in.steps = 64;
  auto samples = HeunSample(*net, edm, in);
  ASSERT_TRUE(samples.ok()) << samples.status();
  const torch::Tensor raw = *samples * std + mean;
  for (int dim = 0; dim < 2; ++dim) {
    std::vector<double> a, b;
    for (int i = 0; i < 4000; ++i) {
      a.push_back(raw.index({i, dim}).item<double>());
      b.push_back(held_out.index({i, dim}).item<double>());
    }
    const double ks = KsStatistic(a, b);
    EXPECT_LT(ks, 0.05) << "dimension " << dim;
    std::printf("MoG dimension %d: KS %.4f (4000 samples vs 4000 held-out)\n", dim, ks);
  }
}

// Episodes of a known linear system s' = A s + B a; a reverse model's sampled windows must obey
// the dynamics far better than randomly paired states do.
class LinearSystemTest : public ::testing::Test {
 protected:
  static constexpr float kA[2][2] = {{0.9f, -0.2f}, {0.2f, 0.9f}};
  static constexpr float kB[2] = {0.5f, -0.3f};

  static void SetUpTestSuite() {
    at::set_num_threads(1);
    Rng rng(5);
    const int episodes = 200, length = 40;
    dataset_ = new Dataset();
    Dataset& d = *dataset_;
    d.env_name = "linear-system";
    d.observations = FloatMatrix(episodes * length, 2);
    d.actions = FloatMatrix(episodes * length, 1);
    d.rewards.assign(episodes * length, 0);
    d.terminals.assign(episodes * length, 0);
    d.timeouts.assign(episodes * length, 0);
    for (int e = 0; e < episodes; ++e) {
      float s[2] = {static_cast<float>(rng.Normal()), static_cast<float>(rng.Normal())};
      for (int t = 0; t < length; ++t) {
        const int row = e * length + t;
        const float a = static_cast<float>(rng.Uniform(-1, 1));
        d.observations.at(row, 0) = s[0];
        d.observations.at(row, 1) = s[1];
        d.actions.at(row, 0) = a;
        d.rewards[row] = -(s[0] * s[0] + s[1] * s[1]);
        const float n0 = kA[0][0] * s[0] + kA[0][1] * s[1] + kB[0] * a;
        const float n1 = kA[1][0] * s[0] + kA[1][1] * s[1] + kB[1] * a;
        s[0] = n0;
        s[1] = n1;
      }
      d.timeouts[e * length + length - 1] = 1;
    }
    TrainOptions options;
    options.direction = Direction::kReverse;
    options.horizon = 4;
    options.net.width = 256;
    options.net.depth = 2;
    options.steps = 3000;
    options.batch = 256;
    options.lr = 1e-3;
    options.ema_decay = 0.95;
    options.seed = 3;
    auto trained = TrainDiffusionModel(d, options);
    ASSERT_TRUE(trained.ok()) << trained.status();
    trained_ = new TrainedModel(std::move(trained).value());
  }
  static void TearDownTestSuite() {
    delete trained_;
    delete dataset_;
  }

  // Conditions: 256 dataset states.
  static FloatMatrix Conditions() {
    FloatMatrix c(256, 2);
    for (int i = 0; i < 256; ++i) {
      c.at(i, 0) = dataset_->observations.at(i * 31, 0);
      c.at(i, 1) = dataset_->observations.at(i * 31, 1);
    }
    return c;
  }

  static FloatMatrix Sample(uint64_t seed) {
    DiffusionModel::SampleOptions options;
    options.seed = seed;
    options.steps = 48;
    auto x = trained_->model->Sample(Conditions(), options);
    EXPECT_TRUE(x.ok()) << x.status();
    return std::move(x).value();
  }

  static Dataset* dataset_;
  static TrainedModel* trained_;
};
Dataset* LinearSystemTest::dataset_ = nullptr;
TrainedModel* LinearSystemTest::trained_ = nullptr;

TEST_F(LinearSystemTest, TrainingLossFalls) {
  const TrainSummary& s = trained_->summary;
  EXPECT_EQ(s.steps_done, 3000);
  EXPECT_FALSE(s.partial);
  EXPECT_LT(s.final_loss, 0.5 * s.first_loss) << s.first_loss << " -> " << s.final_loss;
  EXPECT_EQ(s.episodes_used, 200);
  EXPECT_EQ(s.windows, 200 * (40 - 4));
}

TEST_F(LinearSystemTest, GeneratedTransitionsObeyTheDynamics) {
  const FloatMatrix x = Sample(11);
  const int width = 4;  // (s0, s1, a, r) per column
  double model_residual = 0, random_residual = 0;
  int count = 0;
  for (int r = 0; r < x.rows; ++r) {
    const float* row = x.row(r);
    const float* other = x.row((r + 97) % x.rows);
    for (int i = 1; i <= 4; ++i) {
      const float* prev = row + i * width;        // s_{-i}, a_{-i}
      const float* next = row + (i - 1) * width;  // s_{-i+1}
      const float p0 = kA[0][0] * prev[0] + kA[0][1] * prev[1] + kB[0] * prev[2];
      const float p1 = kA[1][0] * prev[0] + kA[1][1] * prev[1] + kB[1] * prev[2];
      model_residual += (p0 - next[0]) * (p0 - next[0]) + (p1 - next[1]) * (p1 - next[1]);
      const float* rnd = other + (i - 1) * width;
      random_residual += (p0 - rnd[0]) * (p0 - rnd[0]) + (p1 - rnd[1]) * (p1 - rnd[1]);
      ++count;
    }
  }
  const double ratio = model_residual / random_residual;
  std::printf("linear system: residual %.5f vs randomly paired %.5f (ratio %.4f)\n",
              model_residual / count, random_residual / count, ratio);
  EXPECT_LT(ratio, 0.05);
}

TEST_F(LinearSystemTest, ColumnZeroStateEqualsTheConditionExactly) {
  const FloatMatrix x = Sample(12);
  const FloatMatrix c = Conditions();
  for (int r = 0; r < x.rows; ++r) {
    ASSERT_EQ(x.at(r, 0), c.at(r, 0)) << "row " << r;
    ASSERT_EQ(x.at(r, 1), c.at(r, 1)) << "row " << r;
  }
}

TEST_F(LinearSystemTest, SameSeedSameSamplesDifferentSeedDifferentSamples) {
  const FloatMatrix a = Sample(21), b = Sample(21), c = Sample(22);
  EXPECT_EQ(a.data, b.data);
  EXPECT_NE(a.data, c.data);
}

// A point mass whose steps are small against its spread, as in Maze2D: x' = x + 0.05·v',
// v' = 0.9·v + 0.3·a, positions over ±2. The same reverse model at the same small budget, trained
// on absolute states and on increments; the one-step residual of the generated transitions
// (in units of one real step's length) must be lower with increments.
double SlowSystemResidual(StateEncoding encoding) {
  at::set_num_threads(1);
  Rng rng(9);
  const int episodes = 300, length = 30;
  Dataset d;
  d.observations = FloatMatrix(episodes * length, 2);
  d.actions = FloatMatrix(episodes * length, 1);
  d.rewards.assign(episodes * length, 0);
  d.terminals.assign(episodes * length, 0);
  d.timeouts.assign(episodes * length, 0);
  double step_sum = 0;
  for (int e = 0; e < episodes; ++e) {
    double x = 2 * rng.Uniform(-1, 1), v = 0.3 * rng.Normal();
    for (int t = 0; t < length; ++t) {
      const int row = e * length + t;
      const double a = rng.Uniform(-1, 1);
      d.observations.at(row, 0) = static_cast<float>(x);
      d.observations.at(row, 1) = static_cast<float>(v);
      d.actions.at(row, 0) = static_cast<float>(a);
      v = 0.9 * v + 0.3 * a;
      step_sum += std::abs(0.05 * v);
      x += 0.05 * v;
    }
    d.timeouts[e * length + length - 1] = 1;
  }
  const double real_step = step_sum / (episodes * length);
  TrainOptions options;
  options.direction = Direction::kReverse;
  options.horizon = 8;
  options.encoding = {encoding, 1.0};
  options.net.width = 128;
  options.net.depth = 2;
  options.net.time_dim = 128;
  options.steps = 1500;
  options.batch = 256;
  options.lr = 1e-3;
  options.seed = 4;
  auto trained = TrainDiffusionModel(d, options);
  EXPECT_TRUE(trained.ok()) << trained.status();
  if (!trained.ok()) return 0;
  FloatMatrix conditions(256, 2);
  for (int i = 0; i < 256; ++i) {
    conditions.at(i, 0) = d.observations.at(i * 29 + 8, 0);
    conditions.at(i, 1) = d.observations.at(i * 29 + 8, 1);
  }
  DiffusionModel::SampleOptions sample;
  sample.seed = 5;
  sample.steps = 32;
  auto x = trained->model->Sample(conditions, sample);
  EXPECT_TRUE(x.ok()) << x.status();
  if (!x.ok()) return 0;
  const int width = 4;  // (x, v, a, r) per column
  double residual = 0;
  int count = 0;
  for (int r = 0; r < x->rows; ++r) {
    const float* row = x->row(r);
    for (int i = 1; i <= 8; ++i) {
      const float* prev = row + i * width;        // s_{-i}, a_{-i}
      const float* next = row + (i - 1) * width;  // s_{-i+1}
      const double v_next = 0.9 * prev[1] + 0.3 * prev[2];
      residual += std::abs(prev[0] + 0.05 * v_next - next[0]);  // position error
      ++count;
    }
  }
  return residual / count / real_step;
}

TEST(WindowEncodingLearningTest, IncrementWindowsReachALowerOneStepResidualThanAbsoluteStates) {
  const double absolute = SlowSystemResidual(StateEncoding::kAbsolute);
  const double increments = SlowSystemResidual(StateEncoding::kIncrements);
  std::printf("slow point mass, position residual in real steps: absolute %.3f, increments %.3f\n",
              absolute, increments);
  EXPECT_GT(increments, 0);
  EXPECT_LT(increments, 0.5 * absolute);
}

}  // namespace
}  // namespace rtdiff
