// The TD3+BC and IQL loss terms against values computed by hand.
#include "client/rl/agent_losses.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace rtdiff::agent {
namespace {

torch::Tensor Column(std::initializer_list<float> v) {
  return torch::tensor(std::vector<float>(v), torch::kFloat32).reshape({-1, 1});
}

// diff = [1, −2], τ = 0.7: (0.7·1² + 0.3·2²) / 2 = 0.95.
TEST(AgentLossesTest, ExpectileLossWeightsPositiveAndNegativeErrorsByTauAndOneMinusTau) {
  EXPECT_NEAR(ExpectileLoss(Column({1.0f, -2.0f}), 0.7).item<double>(), 0.95, 1e-6);
  // τ = 0.5 is half the mean squared error.
  EXPECT_NEAR(ExpectileLoss(Column({1.0f, -2.0f}), 0.5).item<double>(), 1.25, 1e-6);
}

// q = [1, −3]: λ = 2.5 / mean|q| = 1.25, −λ·mean(q) = 1.25; π = [0.5, 0], a = [0, 1]:
// BC = (0.25 + 1) / 2 = 0.625; loss 1.875. λ is a constant: ∂loss/∂q = −λ/2 = −0.625 each, and
// ∂loss/∂π = 2(π − a)/2 = [0.5, −1].
TEST(AgentLossesTest, Td3BcActorLossIsLambdaScaledQPlusBehaviourCloning) {
  const torch::Tensor q = Column({1.0f, -3.0f}).requires_grad_(true);
  const torch::Tensor pi = Column({0.5f, 0.0f}).requires_grad_(true);
  const torch::Tensor a = Column({0.0f, 1.0f});
  const torch::Tensor loss = Td3BcActorLoss(q, pi, a, 2.5);
  EXPECT_NEAR(loss.item<double>(), 1.875, 1e-6);
  loss.backward();
  EXPECT_NEAR(q.grad()[0][0].item<double>(), -0.625, 1e-6);
  EXPECT_NEAR(q.grad()[1][0].item<double>(), -0.625, 1e-6);
  EXPECT_NEAR(pi.grad()[0][0].item<double>(), 0.5, 1e-6);
  EXPECT_NEAR(pi.grad()[1][0].item<double>(), -1.0, 1e-6);
}

// exp(3·A) for A = [0, 1, 10], clipped at 100: [1, e³, 100].
TEST(AgentLossesTest, AdvantageWeightsAreClippedExponentials) {
  const torch::Tensor w = AdvantageWeights(Column({0.0f, 1.0f, 10.0f}), 3.0, 100.0);
  EXPECT_NEAR(w[0][0].item<double>(), 1.0, 1e-6);
  EXPECT_NEAR(w[1][0].item<double>(), std::exp(3.0), 1e-4);
  EXPECT_NEAR(w[2][0].item<double>(), 100.0, 1e-6);
  EXPECT_FALSE(w.requires_grad());
}

// x = 0.5, mean 0, σ = 0.5: z = 1, log N = −½ − log 0.5 − ½ log 2π = −0.72579; two identical
// dimensions sum to twice that.
TEST(AgentLossesTest, GaussianLogProbSumsOverDimensions) {
  const torch::Tensor x = torch::full({1, 2}, 0.5f);
  const torch::Tensor mean = torch::zeros({1, 2});
  const torch::Tensor log_std = torch::full({2}, std::log(0.5f));
  const double expected = -0.5 - std::log(0.5) - 0.5 * std::log(2 * M_PI);
  EXPECT_NEAR(GaussianLogProb(x, mean, log_std)[0].item<double>(), 2 * expected, 1e-5);
}

}  // namespace
}  // namespace rtdiff::agent
