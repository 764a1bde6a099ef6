#include "common/analysis/synthesis_analysis.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>

#include "common/env/env_registry.h"
#include "common/env/maze2d_dataset_generator.h"
#include "common/env/maze_layout.h"

namespace rtdiff {
namespace {

constexpr int64_t kUmazeSteps = 20000;

// Index of the reward and of next_obs[0] in the transition vector of a Maze2D set (ds 4, da 2).
constexpr size_t kRewardDim = 6;
constexpr size_t kNextX = 7;

// The dataset's own transitions (consecutive rows within an episode) as a TransitionBatch, one
// trajectory per episode.
TransitionBatch RealAsSynthetic(const Dataset& d) {
  TransitionBatch b;
  int64_t n = 0;
  const std::vector<EpisodeRange> episodes = SplitEpisodes(d);
  for (const EpisodeRange& e : episodes) n += e.length() - 1;
  b.observations = FloatMatrix(n, d.obs_dim());
  b.next_observations = FloatMatrix(n, d.obs_dim());
  b.actions = FloatMatrix(n, d.action_dim());
  int64_t r = 0;
  for (const EpisodeRange& e : episodes) {
    if (e.length() < 2) continue;
    TrajectoryRecord rec;
    rec.first_transition = r;
    rec.length = e.length() - 1;
    for (int64_t t = e.begin; t + 1 < e.end; ++t, ++r) {
      std::copy_n(d.observations.row(t), d.obs_dim(), b.observations.row(r));
      std::copy_n(d.observations.row(t + 1), d.obs_dim(), b.next_observations.row(r));
      std::copy_n(d.actions.row(t), d.action_dim(), b.actions.row(r));
      b.rewards.push_back(d.rewards[t]);
      b.terminals.push_back(0);
      b.timeouts.push_back(t + 2 == e.end);
    }
    b.trajectories.push_back(rec);
  }
  return b;
}

class SynthesisAnalysisTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    env_ = new EnvSpec(FindEnvSpec("maze2d-umaze").value());
    Maze2dGeneratorOptions options;
    options.steps = kUmazeSteps;
    options.seed = 1;
    options.action_noise = 0.5;
    umaze_ = new Dataset(GenerateMaze2dDataset(*env_, options).value());
  }
  static void TearDownTestSuite() {
    delete umaze_;
    delete env_;
  }

  static const OodDetector& RawDetector() {
    static const OodDetector* detector = [] {
      OodOptions options;
      options.features = "raw";
      return OodDetector::Fit(*umaze_, options).value().release();
    }();
    return *detector;
  }

  static EnvSpec* env_;
  static Dataset* umaze_;
};

EnvSpec* SynthesisAnalysisTest::env_ = nullptr;
Dataset* SynthesisAnalysisTest::umaze_ = nullptr;

TEST_F(SynthesisAnalysisTest, RealTransitionsAnalysedAsSyntheticMatchTheData) {
  const TransitionBatch synthetic = RealAsSynthetic(*umaze_);
  auto report = AnalyzeSynthesis(*umaze_, synthetic, &RawDetector(), env_, AnalysisOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  const int64_t episodes = static_cast<int64_t>(SplitEpisodes(*umaze_).size());
  EXPECT_EQ(report->real_transitions_total, kUmazeSteps - episodes);
  EXPECT_EQ(report->real_transitions, report->real_transitions_total);
  EXPECT_EQ(report->synthetic_transitions, report->real_transitions);
  ASSERT_EQ(report->ks_per_dim.size(), 11u);
  ASSERT_EQ(report->dim_names.size(), 11u);
  EXPECT_EQ(report->dim_names[kRewardDim], "reward");
  EXPECT_EQ(report->dim_names[kNextX], "next_obs[0]");
  for (double ks : report->ks_per_dim) EXPECT_EQ(ks, 0.0);
  EXPECT_EQ(report->ks_mean, 0.0);
  EXPECT_NEAR(report->corr_similarity, 1.0, 1e-12);
  EXPECT_EQ(report->corr_pairs, 55);  // 11 dims, none constant

  // Consecutive rows of the generator are true MuJoCo steps; what remains is float32 rounding
  // of the stored states (measured: mean 3.0e-14, normalised mean 6.4e-15).
  ASSERT_TRUE(report->model_error.has_value());
  ASSERT_TRUE(report->real_model_error.has_value());
  std::printf("[real as synthetic] model error mean %.3g median %.3g normalised mean %.3g\n",
              report->model_error->mean, report->model_error->median,
              report->model_error->normalized_mean);
  EXPECT_LT(report->model_error->mean, 3e-13);
  EXPECT_LT(report->model_error->normalized_mean, 1e-13);
  EXPECT_EQ(report->model_error->transitions, report->synthetic_transitions);
  EXPECT_DOUBLE_EQ(report->real_model_error->mean, report->model_error->mean);
  // A real step moves the ball 0.03 on average here; the soft contacts never push it 0.02 into a
  // wall.
  EXPECT_GT(report->model_error->mean_step_length, 0.01);
  EXPECT_LT(report->model_error->mean_step_length, 0.1);
  EXPECT_DOUBLE_EQ(report->model_error->mean_step_length,
                   report->real_model_error->mean_step_length);
  EXPECT_EQ(report->model_error->wall_penetration, 0.0);

  ASSERT_TRUE(report->transition_types.has_value());
  EXPECT_EQ(report->transition_types->in2in, 1.0);  // every dataset state has d <= 1
  EXPECT_EQ(report->transition_types->states_beyond_dis_m, 0.0);
  int64_t multi_row_episodes = 0;  // a single-row episode has no transition
  for (const EpisodeRange& e : SplitEpisodes(*umaze_)) multi_row_episodes += e.length() >= 2;
  EXPECT_EQ(report->trajectories, multi_row_episodes);
}

TEST_F(SynthesisAnalysisTest, RealTransitionsAreSubsampledToTheCap) {
  AnalysisOptions options;
  options.max_real_transitions = 2000;
  options.max_model_error_transitions = 500;
  auto report = AnalyzeSynthesis(*umaze_, RealAsSynthetic(*umaze_), nullptr, env_, options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->real_transitions, 2000);
  EXPECT_GT(report->real_transitions_total, 2000);
  EXPECT_EQ(report->real_model_error->transitions, 2000);
  EXPECT_EQ(report->model_error->transitions, 500);
  // A uniform subsample of the same distribution: KS at the sampling noise of n = 2000
  // (1.63 / sqrt(n) ≈ 0.036 is the 1% critical value).
  EXPECT_LT(report->ks_mean, 0.036);
  EXPECT_GT(report->corr_similarity, 0.97);
}

// Perturbations of the dataset's own transitions with statistics known in closed form.
struct Perturbation {
  std::string name;
  std::function<void(TransitionBatch&)> apply;
  std::function<void(const AnalysisReport&, const Dataset&)> check;
};

TEST_F(SynthesisAnalysisTest, KnownPerturbationsGiveTheExpectedStatistics) {
  const double sigma_x = ComputeColumnStats(umaze_->observations).std[0] + 1e-5;
  double reward_ones = 0;
  for (float r : umaze_->rewards) reward_ones += r;
  const std::vector<Perturbation> cases = {
      {"next_obs[0] + 0.1",
       [](TransitionBatch& b) {
         for (int64_t i = 0; i < b.size(); ++i) b.next_observations.at(i, 0) += 0.1f;
       },
       [&](const AnalysisReport& r, const Dataset&) {
         // e = 0.1² for every transition (up to float rounding of the shifted value).
         EXPECT_NEAR(r.model_error->mean, 0.01, 1e-6);
         EXPECT_NEAR(r.model_error->median, 0.01, 1e-6);
         EXPECT_NEAR(r.model_error->normalized_mean, 0.01 / (sigma_x * sigma_x) / 4, 1e-6);
         // A shift leaves every correlation as it was.
         EXPECT_NEAR(r.corr_similarity, 1.0, 1e-9);
         for (size_t k = 0; k < r.ks_per_dim.size(); ++k) {
           if (k == kNextX) {
             EXPECT_GT(r.ks_per_dim[k], 0.02);
           } else {
             EXPECT_EQ(r.ks_per_dim[k], 0.0) << r.dim_names[k];
           }
         }
       }},
      {"rewards all 0",
       [](TransitionBatch& b) { std::fill(b.rewards.begin(), b.rewards.end(), 0.0f); },
       [&](const AnalysisReport& r, const Dataset&) {
         // F_syn(0) = 1 against F_real(0) = 1 − (share of reward-1 real transitions).
         double ones = 0;
         for (const EpisodeRange& e : SplitEpisodes(*umaze_)) {
           for (int64_t t = e.begin; t + 1 < e.end; ++t) ones += umaze_->rewards[t];
         }
         EXPECT_NEAR(r.ks_per_dim[kRewardDim], ones / r.real_transitions, 1e-12);
         EXPECT_NEAR(r.ks_mean, r.ks_per_dim[kRewardDim] / 11, 1e-12);
         EXPECT_LT(r.model_error->mean, 3e-13);
         // The reward's 10 pairs now score 1 − |ρ_real| / 2 each.
         EXPECT_LT(r.corr_similarity, 1.0);
       }},
      {"obs[1] negated",
       [](TransitionBatch& b) {
         for (int64_t i = 0; i < b.size(); ++i) b.observations.at(i, 1) *= -1.0f;
       },
       [&](const AnalysisReport& r, const Dataset&) {
         // Every pair with obs[1] flips sign: 10 of 55 pairs score 1 − |ρ| instead of 1.
         EXPECT_LT(r.corr_similarity, 1.0 - 1e-3);
         EXPECT_GT(r.ks_per_dim[1], 0.5);
         EXPECT_GT(r.model_error->mean, 1.0);  // s' no longer follows from s
       }},
      {"every step doubled",
       [](TransitionBatch& b) {
         for (int64_t i = 0; i < b.size(); ++i) {
           for (int k = 0; k < 2; ++k) {
             b.next_observations.at(i, k) += b.next_observations.at(i, k) - b.observations.at(i, k);
           }
         }
       },
       [&](const AnalysisReport& r, const Dataset&) {
         EXPECT_NEAR(r.model_error->mean_step_length, 2 * r.real_model_error->mean_step_length,
                     1e-6);
       }},
      {"one transition in ten moved into the wall below the goal",
       [](TransitionBatch& b) {
         for (int64_t i = 0; i < b.size(); i += 10) {
           b.observations.at(i, 0) = 1.8f;  // centre of wall cell (2, 1)
           b.observations.at(i, 1) = 0.8f;
         }
       },
       [&](const AnalysisReport& r, const Dataset&) {
         EXPECT_NEAR(r.model_error->wall_penetration, 0.1, 0.001);
         EXPECT_EQ(r.real_model_error->wall_penetration, 0.0);
       }},
  };
  ASSERT_GT(reward_ones, 0);  // the data has rewards to zero
  for (const Perturbation& c : cases) {
    SCOPED_TRACE(c.name);
    TransitionBatch synthetic = RealAsSynthetic(*umaze_);
    c.apply(synthetic);
    auto report = AnalyzeSynthesis(*umaze_, synthetic, nullptr, env_, AnalysisOptions());
    ASSERT_TRUE(report.ok()) << report.status();
    ASSERT_TRUE(report->model_error.has_value());
    c.check(*report, *umaze_);
  }
}

TEST_F(SynthesisAnalysisTest, TransitionTypesOnHandMadeStatesCountWallStatesAsOut) {
  const OodDetector& detector = RawDetector();
  const MazeLayout layout = MazeLayout::Parse(env_->layout).value();
  // In: dataset states (d <= 1 by construction). Out: the centres of the wall cells (2, 1) and
  // (2, 2) between the arms of the U, 0.5 deep inside the wall, with dataset velocities.
  std::vector<std::array<float, 4>> in_states, out_states;
  for (int64_t t : {100, 5000, 12000}) {
    const float* s = umaze_->observations.row(t);
    in_states.push_back({s[0], s[1], s[2], s[3]});
  }
  for (int col : {1, 2}) {
    ASSERT_TRUE(layout.IsWall(2, col));
    const float x = static_cast<float>(2 + 1 - MazeLayout::kBodyOffset);
    const float y = static_cast<float>(col + 1 - MazeLayout::kBodyOffset);
    out_states.push_back({x, y, 0.3f, -0.2f});
    out_states.push_back({x, y, -0.5f, 0.1f});
  }
  for (const auto& s : out_states) ASSERT_GT(detector.NormalizedDistance(s.data()), 1.5);

  // 4 in→in, 3 in→out, 2 out→in, 1 out→out, each its own trajectory of one transition.
  struct Pair {
    const std::array<float, 4>& from;
    const std::array<float, 4>& to;
  };
  const std::vector<Pair> pairs = {{in_states[0], in_states[1]},  {in_states[1], in_states[2]},
                                   {in_states[2], in_states[0]},  {in_states[0], in_states[0]},
                                   {in_states[0], out_states[0]}, {in_states[1], out_states[1]},
                                   {in_states[2], out_states[2]}, {out_states[3], in_states[0]},
                                   {out_states[0], in_states[1]}, {out_states[1], out_states[2]}};
  TransitionBatch b;
  const int64_t n = static_cast<int64_t>(pairs.size());
  b.observations = FloatMatrix(n, 4);
  b.next_observations = FloatMatrix(n, 4);
  b.actions = FloatMatrix(n, 2);
  for (int64_t i = 0; i < n; ++i) {
    std::copy_n(pairs[i].from.data(), 4, b.observations.row(i));
    std::copy_n(pairs[i].to.data(), 4, b.next_observations.row(i));
    b.rewards.push_back(0);
    b.terminals.push_back(0);
    b.timeouts.push_back(1);
    TrajectoryRecord rec;
    rec.first_transition = i;
    rec.length = 1;
    b.trajectories.push_back(rec);
  }
  auto report = AnalyzeSynthesis(*umaze_, b, &detector, nullptr, AnalysisOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_TRUE(report->transition_types.has_value());
  const TransitionTypeStats& t = *report->transition_types;
  EXPECT_EQ(t.transitions, 10);
  EXPECT_DOUBLE_EQ(t.in2in, 0.4);
  EXPECT_DOUBLE_EQ(t.in2out, 0.3);
  EXPECT_DOUBLE_EQ(t.out2in, 0.2);
  EXPECT_DOUBLE_EQ(t.out2out, 0.1);
  // 20 trajectory states (from and to of each), 7 of them in the wall.
  EXPECT_EQ(t.states, 20);
  EXPECT_DOUBLE_EQ(t.states_beyond_dis_m, 7.0 / 20.0);
  EXPECT_FALSE(report->model_error.has_value());  // no env given
}

TEST_F(SynthesisAnalysisTest, LengthHistogramCountsEveryTrajectoryIncludingEmptyOnes) {
  // Trajectories of lengths 0, 2, 2, 3 over the first 7 of the dataset's transitions.
  TransitionBatch source = RealAsSynthetic(*umaze_);
  source.trajectories.clear();
  int64_t first = 0;
  for (int64_t length : {0, 2, 2, 3}) {
    TrajectoryRecord rec;
    rec.first_transition = first;
    rec.length = length;
    first += length;
    source.trajectories.push_back(rec);
  }
  TransitionBatch b;
  b.observations = FloatMatrix(0, 4);
  b.next_observations = FloatMatrix(0, 4);
  b.actions = FloatMatrix(0, 2);
  b.Append(source, 7);
  ASSERT_EQ(b.size(), 7);
  auto report = AnalyzeSynthesis(*umaze_, b, nullptr, nullptr, AnalysisOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->trajectories, 4);
  EXPECT_EQ(report->length_histogram, (std::vector<int64_t>{1, 0, 2, 1}));
  EXPECT_DOUBLE_EQ(report->mean_length, 7.0 / 4.0);
  const std::vector<EpisodeRange> spans = SyntheticTrajectorySpans(b);
  ASSERT_EQ(spans.size(), 3u);  // the empty trajectory has no rows
  EXPECT_EQ(spans[2].begin, 4);
  EXPECT_EQ(spans[2].end, 7);
}

TEST_F(SynthesisAnalysisTest, DiversityIsTheMeanPairwiseDistanceWithinEachInitialState) {
  // Four trajectories: three share (job 0, state 5) — lengths 2, 3, 0 — and one is alone
  // (job 1, state 5). Their obs are hand-set offsets of one dataset state along x only.
  const double sx = ComputeColumnStats(umaze_->observations).std[0] + 1e-5;
  TransitionBatch b;
  b.observations = FloatMatrix(6, 4);
  b.next_observations = FloatMatrix(6, 4);
  b.actions = FloatMatrix(6, 2);
  const std::vector<float> x = {0.0f, 0.0f, 0.3f, 0.5f, 0.7f, 9.0f};  // rows 0-1, 2-4, 5
  for (int64_t r = 0; r < 6; ++r) {
    std::copy_n(umaze_->observations.row(0), 4, b.observations.row(r));
    b.observations.row(r)[0] += x[r];
    std::copy_n(umaze_->observations.row(0), 4, b.next_observations.row(r));
    b.rewards.push_back(0);
    b.terminals.push_back(0);
    b.timeouts.push_back(r == 1 || r == 4 || r == 5);
  }
  auto record = [](int64_t job, int64_t first, int64_t length) {
    TrajectoryRecord t;
    t.job = job;
    t.state_index = 5;
    t.first_transition = first;
    t.length = length;
    return t;
  };
  b.trajectories = {record(0, 0, 2), record(0, 2, 3), record(0, 5, 0), record(1, 5, 1)};
  auto report = AnalyzeSynthesis(*umaze_, b, nullptr, nullptr, AnalysisOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_TRUE(report->diversity.has_value());
  // Only the first two qualify (the empty one has no common step; job 1's is alone): m = 2,
  // differences 0.3 and 0.5 in x, none elsewhere.
  EXPECT_EQ(report->diversity->pairs, 1);
  EXPECT_EQ(report->diversity->groups, 1);
  const double expected = std::sqrt(((0.3 / sx) * (0.3 / sx) + (0.5 / sx) * (0.5 / sx)) / 8.0);
  EXPECT_NEAR(report->diversity->mean_pairwise_distance, expected, 1e-6);

  b.trajectories[1].state_index = 6;  // no two trajectories share an initial state now
  report = AnalyzeSynthesis(*umaze_, b, nullptr, nullptr, AnalysisOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_FALSE(report->diversity.has_value());
}

TEST_F(SynthesisAnalysisTest, MismatchedDimsAndBadOptionsAreRefusedNamingThePart) {
  const TransitionBatch good = RealAsSynthetic(*umaze_);
  TransitionBatch narrow_obs = good;
  narrow_obs.observations = FloatMatrix(good.size(), 3);
  narrow_obs.next_observations = FloatMatrix(good.size(), 3);
  TransitionBatch wide_action = good;
  wide_action.actions = FloatMatrix(good.size(), 3);
  struct Case {
    std::string name;
    const TransitionBatch* batch;
    AnalysisOptions options;
    std::string expected;
  };
  AnalysisOptions bad_cap;
  bad_cap.max_real_transitions = 0;
  AnalysisOptions bad_threshold;
  bad_threshold.in_threshold = 0;
  const TransitionBatch empty;
  const std::vector<Case> cases = {
      {"obs dims", &narrow_obs, AnalysisOptions(), "obs_dim"},
      {"action dims", &wide_action, AnalysisOptions(), "action_dim"},
      {"empty", &empty, AnalysisOptions(), "no transitions"},
      {"cap", &good, bad_cap, "max_real_transitions"},
      {"threshold", &good, bad_threshold, "in_threshold"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    auto report = AnalyzeSynthesis(*umaze_, *c.batch, nullptr, nullptr, c.options);
    ASSERT_FALSE(report.ok());
    EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(report.status().message().find(c.expected), std::string::npos)
        << report.status().message();
  }
}

}  // namespace
}  // namespace rtdiff
