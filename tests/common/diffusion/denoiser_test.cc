#include "common/diffusion/denoiser.h"

#include <ATen/CPUGeneratorImpl.h>
#include <gtest/gtest.h>

#include "common/diffusion/edm.h"

namespace rtdiff {
namespace {

struct Shape {
  int64_t width, depth, batch, sample_dim, cond_dim;
  int64_t time_dim = 128;
};

class DenoiserTest : public ::testing::TestWithParam<Shape> {
 protected:
  static DenoiserConfig Config(int64_t width, int64_t depth, int64_t time_dim = 128) {
    DenoiserConfig config;
    config.width = width;
    config.depth = depth;
    config.time_dim = time_dim;
    return config;
  }
};

// ForwardInference rounds differently from forward() (the bias joins the residual before the
// product is accumulated onto it). Measured max |difference| / max |output| over the shapes
// below: 6.9e-8 to 4.0e-7 (the largest at W = 1024, depth 6), with 1 or 2 OpenBLAS threads; the
// tolerance is 10x the largest.
constexpr double kRelativeTolerance = 4e-6;

TEST_P(DenoiserTest, ForwardInferenceMatchesForward) {
  const Shape s = GetParam();
  Denoiser net(s.sample_dim, s.cond_dim, Config(s.width, s.depth, s.time_dim), /*seed=*/7);
  at::Generator gen = at::detail::createCPUGenerator(11);
  const torch::Tensor x = torch::randn({s.batch, s.sample_dim}, gen);
  const torch::Tensor c_noise = torch::randn({s.batch}, gen);
  const torch::Tensor cond = torch::randn({s.batch, s.cond_dim}, gen);
  torch::Tensor expected;
  {
    torch::NoGradGuard no_grad;
    expected = net->forward(x, c_noise, cond);
  }
  c10::InferenceMode inference;
  DenoiserWorkspace ws = net->MakeWorkspace(s.batch);
  net->SetCondition(ws, cond);
  torch::Tensor out = torch::empty({s.batch, s.sample_dim});
  net->ForwardInference(x, c_noise, ws, out);
  const double scale = expected.abs().max().item<double>();
  const double residual = (out - expected).abs().max().item<double>();
  EXPECT_LE(residual, kRelativeTolerance * scale)
      << "residual " << residual << " at output scale " << scale;
  // A second call with the same workspace (its buffers now hold the first call's values) gives
  // bit-for-bit the same output: nothing leaks from one evaluation into the next.
  torch::Tensor again = torch::empty_like(out);
  net->ForwardInference(x, c_noise, ws, again);
  EXPECT_TRUE(torch::equal(out, again));
}

INSTANTIATE_TEST_SUITE_P(Shapes, DenoiserTest,
                         ::testing::Values(Shape{64, 2, 3, 10, 4},       // tiny, conditional
                                           Shape{256, 3, 37, 231, 4},    // Maze2D dims, odd batch
                                           Shape{128, 1, 5, 12, 0},      // unconditional
                                           Shape{1024, 6, 256, 231, 4},  // the CPU default
                                           Shape{512, 4, 19, 231, 4, 256},  // DefaultTimeDim
                                           Shape{32, 0, 1, 7, 0}));         // no blocks, one row

TEST_F(DenoiserTest, MacsPerRowIsTheSumOverLinearShapesWhichMatchTheParameters) {
  const DenoiserConfig config = Config(96, 3);
  Denoiser net(231, 4, config, 1);
  const auto shapes = net->LinearShapes();
  ASSERT_EQ(shapes.size(), static_cast<size_t>(4 + config.depth + 1));
  int64_t macs = 0, params = 0;
  for (const auto& [in, out] : shapes) {
    macs += in * out;
    params += in * out + out;  // weight and bias
  }
  EXPECT_EQ(net->MacsPerRow(), macs);
  int64_t actual_params = 0;
  for (const auto& p : net->parameters()) actual_params += p.numel();
  EXPECT_EQ(actual_params, params);
  EXPECT_EQ(shapes.front(), std::make_pair(config.fourier_dim + 1, config.time_dim));
  EXPECT_EQ(shapes[2], std::make_pair(int64_t{231 + 4}, config.time_dim));
  EXPECT_EQ(shapes.back(), std::make_pair(config.width, int64_t{231}));
}

TEST_F(DenoiserTest, PaperWidth4096BuildsAndRunsOneSamplingStep) {
  Denoiser net(231, 4, Config(4096, 6), 3);
  at::Generator gen = at::detail::createCPUGenerator(5);
  HeunSamplerInputs in;
  in.initial_noise = torch::randn({2, 231}, gen);
  in.cond = torch::randn({2, 4}, gen);
  in.inpaint = in.cond;
  in.churn_generator = &gen;
  in.steps = 1;
  absl::StatusOr<torch::Tensor> x = HeunSample(*net, EdmConfig{}, in);
  ASSERT_TRUE(x.ok()) << x.status();
  ASSERT_EQ(x->sizes(), (std::vector<int64_t>{2, 231}));
  EXPECT_TRUE(torch::isfinite(*x).all().item<bool>());
  EXPECT_TRUE(torch::equal(x->narrow(1, 0, 4), in.cond));
}

}  // namespace
}  // namespace rtdiff
