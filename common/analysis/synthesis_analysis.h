// SynthesisAnalysis: how good a synthetic transition set is, judged against the dataset it was
// trained on (docs/algorithm.md §7; RTDiff paper Table 7 and appendix C.6; SynthER's data-quality
// table).
//
// Every statistic is over the *transition vector* v = (obs[0..ds), action[0..da), reward,
// next_obs[0..ds)) of 2·ds + da + 1 dimensions:
//
//   ks_per_dim[k]     two-sample Kolmogorov–Smirnov statistic sup_x |F_syn(x) − F_real(x)| of
//                     dimension k (0 = same marginal, 1 = disjoint); ks_mean is their mean.
//                     (SynthER reports 1 − ks_mean as its "marginal" score.)
//   corr_similarity   SDMetrics' CorrelationSimilarity, as SynthER reports it: for every pair of
//                     dimensions i < j, 1 − |ρ_syn(i,j) − ρ_real(i,j)| / 2 with ρ the Pearson
//                     correlation, averaged over the pairs. 1 = identical correlation matrices,
//                     0 = opposite (every +1 became −1). Pairs with a dimension that is constant in
//                     the real data are skipped (no trend to match); a dimension constant in the
//                     synthetic data has correlation 0 with everything there. NaN when no pair is
//                     left.
//   model error       for a transition (s, a, s'), e = ‖T(s, a) − s'‖² where T is the real MuJoCo
//                     simulator (Environment::SetStateFromObservation(s), Step(a); locomotion
//                     with x = 0, which no dynamics depend on; an (s, a) the simulator cannot
//                     step is counted as diverged, not averaged); reported as the mean and the
//                     median over transitions. "Normalised" divides each state dimension by the
//                     dataset's scale before squaring and averages over dimensions:
//                       e_norm = (1/ds) Σ_k ((T(s,a)_k − s'_k) / (σ_k + 1e-5))²
//                     with σ_k the population std of observation column k over the whole dataset
//                     (the z-score of docs/algorithm.md §1), so e_norm is the squared one-step
//                     error in units of the data's spread, comparable across dimensions and
//                     environments. The same statistics for the dataset's own transitions are the
//                     baseline (≈ 0 for rtdiff-generated Maze2D data, whose consecutive rows are
//                     true MuJoCo steps).
//   step length       mean over transitions of ‖s'_xy − s_xy‖, the distance the ball moves in one
//                     step (Maze2D's position dims 0 and 1), or for locomotion ‖(s' − s)/σ‖ (the
//                     whole z-scored state), beside the same for the dataset's own transitions:
//                     a model whose steps are too long has not learnt the dynamics even where
//                     each state looks plausible.
//   wall penetration  (Maze2D) the share of transitions whose s or s' puts the ball (radius 0.1)
//   more than
//                     0.02 into a wall box (centre closer than 0.08 to it): states the simulator
//                     never produces (its soft contacts penetrate at most ~0.016), whose
//                     transitions carry most of the mean model error.
//   transition types  with the OOD detector's d(s) (docs/algorithm.md §5) and "in" = d ≤
//   in_threshold
//                     (1.0): the fractions of transitions In2In / In2Out / Out2In / Out2Out, obs
//                     being "from" and next_obs "to". states_beyond_dis_m is the share of
//                     trajectory states (every transition's obs plus the next_obs of each
//                     trajectory's last transition) with d > dis_m (1.5).
//   diversity         how far apart the trajectories of one initial state are (the effect noise
//                     control is for, docs/algorithm.md §6): trajectories sharing (job,
//                     state_index) are the n noises of one s0; for two of them with m = the shorter
//                     kept length ≥ 1, their distance is the RMS over their first m transitions'
//                     obs of the normalised state difference, sqrt((1/(m·ds)) Σ_t Σ_k ((a_tk −
//                     b_tk)/σ_k)²) (σ_k as for the model error). Reported as the mean over every
//                     such pair of every group. Needs TrajectoryRecords; unset when no pair
//                     qualifies.
//   lengths           the trajectory-length histogram (count of trajectories per length 0..max,
//                     from the batch's TrajectoryRecords, zero-length trajectories included) and
//                     the mean length.
//
// Real transitions are the dataset's rows (obs[t], action[t], reward[t], next_observations[t])
// when the file has next_observations, else consecutive rows within an episode
// (obs[t], action[t], reward[t], obs[t+1]) for every t that is not an episode's last row. They are
// uniformly subsampled (seeded) to at most `max_real_transitions`.
//
// Thread-safety: AnalyzeSynthesis is a pure function of its arguments (it builds its own
// simulator), safe to call concurrently.
#ifndef RTDIFF_COMMON_ANALYSIS_SYNTHESIS_ANALYSIS_H_
#define RTDIFF_COMMON_ANALYSIS_SYNTHESIS_ANALYSIS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/data/dataset.h"
#include "common/data/transition_batch.h"
#include "common/env/env_registry.h"
#include "common/ood/ood_detector.h"
#include "common/synthesis/synthesis_options.h"

namespace rtdiff {

struct AnalysisOptions {
  // Real transitions used for KS, correlations and the model-error baseline: a uniform random
  // subsample of at most this many (for speed). Must be >= 1. Default 200000.
  int64_t max_real_transitions = 200000;
  // Synthetic transitions stepped through the simulator for the model error: a uniform random
  // subsample of at most this many; 0 = all of them. Must be >= 0. Default 0 (all).
  int64_t max_model_error_transitions = 0;
  // Seeds both subsamples. Default 0.
  uint64_t seed = 0;
  // A state is "in" the data when d(s) <= in_threshold. Must be > 0. Default 1.0 (docs/algorithm.md
  // §7).
  double in_threshold = 1.0;
  // The OOD cut threshold dis_M for states_beyond_dis_m. Must be > 0. Default: synthesis's
  // (docs/algorithm.md §5).
  double dis_m = kDisMOption.default_value;
};

// INVALID_ARGUMENT naming the field when an option is out of range.
[[nodiscard]] absl::Status ValidateAnalysisOptions(const AnalysisOptions& options);

// ‖T(s,a) − s'‖² over a set of transitions (see the top of this file).
struct ModelErrorStats {
  int64_t transitions = 0;  // transitions stepped
  int64_t diverged = 0;     // of them, (s, a) the simulator could not step (not in the errors)
  double mean = 0;
  double median = 0;
  double normalized_mean = 0;
  double normalized_median = 0;
  double mean_step_length = 0;  // Maze2D: mean ‖s'_xy − s_xy‖; else ‖(s' − s)/std‖ (see the top)
  double wall_penetration = 0;  // share of transitions with s or s' inside a wall (see above)
};

// Transition types by OOD distance (see the top of this file). The four fractions sum to 1.
struct TransitionTypeStats {
  int64_t transitions = 0;
  double in2in = 0;
  double in2out = 0;
  double out2in = 0;
  double out2out = 0;
  int64_t states = 0;              // trajectory states scored
  double states_beyond_dis_m = 0;  // fraction of them with d > dis_m
};

// Mean pairwise distance between the trajectories of one initial state (see the top of this file).
struct DiversityStats {
  int64_t groups = 0;  // initial states with at least one qualifying pair
  int64_t pairs = 0;   // pairs averaged over
  double mean_pairwise_distance = 0;
};

struct AnalysisReport {
  int64_t synthetic_transitions = 0;
  int64_t real_transitions = 0;        // real transitions used (after subsampling)
  int64_t real_transitions_total = 0;  // real transitions available

  // The transition-vector dimensions: "obs[0]", …, "action[0]", …, "reward", "next_obs[0]", ….
  std::vector<std::string> dim_names;
  std::vector<double> ks_per_dim;  // one per dim_names entry
  double ks_mean = 0;
  double corr_similarity = 0;
  int64_t corr_pairs = 0;  // dimension pairs the similarity averages over

  // Set when an environment was given.
  std::optional<ModelErrorStats> model_error;       // the synthetic transitions
  std::optional<ModelErrorStats> real_model_error;  // the real transitions (baseline)
  // Set when a detector was given.
  std::optional<TransitionTypeStats> transition_types;

  std::optional<DiversityStats> diversity;

  int64_t trajectories = 0;
  std::vector<int64_t> length_histogram;  // [max length + 1]: trajectories of each length
  double mean_length = 0;
};

// Analyses `synthetic` against `real` as described at the top of this file. `detector` may be
// null (transition types are skipped), and so may `env` (the model error is skipped; pass null
// when the environment is unknown). Nothing is retained.
// INVALID_ARGUMENT, naming the part, when an option is out of range, the synthetic set is empty,
// its arrays disagree in length or a TrajectoryRecord points outside it, `real` fails
// ValidateDataset or has no transition (every episode a single row), the dims of `real` and
// `synthetic` disagree, the detector's obs_dim is not the data's, or `env`'s observation/action
// sizes (4 / 2 for Maze2D) are not the data's. INTERNAL when the simulator cannot be built.
[[nodiscard]] absl::StatusOr<AnalysisReport> AnalyzeSynthesis(const Dataset& real,
                                                              const TransitionBatch& synthetic,
                                                              const OodDetector* detector,
                                                              const EnvSpec* env,
                                                              const AnalysisOptions& options);

// The rows [begin, end) of each trajectory of `batch` that has at least one transition, in order:
// from batch.trajectories when present, else split at `terminals | timeouts` (SplitEpisodes).
std::vector<EpisodeRange> SyntheticTrajectorySpans(const TransitionBatch& batch);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ANALYSIS_SYNTHESIS_ANALYSIS_H_
