#include "client/cli/analyze_command.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/cli_support.h"
#include "client/cli/python_plot.h"
#include "common/analysis/synthesis_analysis.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/checkpoint/checkpoint.h"
#include "common/data/d4rl_hdf5.h"
#include "common/data/dataset_file.h"
#include "common/env/env_registry.h"
#include "common/env/maze_layout.h"
#include "common/ood/ood_detector.h"
#include "common/synthesis/synthesizer.h"

namespace rtdiff::cli {
namespace {

namespace fs = std::filesystem;

constexpr char kPlotScriptEnv[] = "RTDIFF_PLOT_SCRIPT";
constexpr char kPlotScriptName[] = "plot_trajectories.py";
constexpr int64_t kMaxCoveragePoints = 50000;

struct AnalyzeFlags {
  std::string model;
  std::string data;
  std::string synthetic;
  bool json = false;
  std::string plot;
  int64_t plot_trajectories = 30;
  uint64_t seed = 0;
  int64_t max_real_transitions = 200000;
  double dis_m = AnalysisOptions().dis_m;
};

absl::Status RequireExists(const std::string& flag, const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(flag, ": ", path, ": no such file or directory"));
  }
  return absl::OkStatus();
}

absl::Status DimsMismatch(const std::string& what, const std::string& flag, const std::string& path,
                          int64_t got, const std::string& model, int64_t expected) {
  return absl::FailedPreconditionError(absl::StrCat("dims mismatch: ", flag, " ", path, " has ",
                                                    what, " ", got, ", the model ", model, " has ",
                                                    expected));
}

// Everything the analysis needs, loaded and checked against each other.
struct Inputs {
  Checkpoint checkpoint;
  std::shared_ptr<const OodDetector> detector;  // null when the checkpoint has none
  Dataset data;
  TransitionBatch synthetic;
  std::optional<EnvSpec> env;  // unset when the model error is skipped
  std::vector<std::string> notes;
};

absl::StatusOr<Inputs> LoadInputs(const AnalyzeFlags& f) {
  RTDIFF_RETURN_IF_ERROR(RequireExists("--model", f.model));
  RTDIFF_RETURN_IF_ERROR(RequireExists("--synthetic", f.synthetic));
  Inputs in;
  RTDIFF_ASSIGN_OR_RETURN(in.checkpoint, LoadCheckpoint(f.model));
  const ModelSpec& spec = in.checkpoint.model->spec();
  const int64_t ds = spec.layout.obs_dim, da = spec.layout.action_dim;
  RTDIFF_ASSIGN_OR_RETURN(in.detector, LoadOodDetector(in.checkpoint));
  if (in.detector == nullptr) {
    in.notes.push_back(
        absl::StrCat("the checkpoint has no ", kOodDetectorFile, ": transition types skipped"));
  }

  absl::StatusOr<Dataset> data = ReadDataset(f.data);
  if (!data.ok()) {
    return absl::Status(data.status().code(), absl::StrCat("--data: ", data.status().message()));
  }
  in.data = *std::move(data);
  std::string synthetic_env;
  RTDIFF_ASSIGN_OR_RETURN(in.synthetic, ReadSyntheticTransitions(f.synthetic, &synthetic_env));
  if (in.data.obs_dim() != ds) {
    return DimsMismatch("obs_dim", "--data", f.data, in.data.obs_dim(), f.model, ds);
  }
  if (in.data.action_dim() != da) {
    return DimsMismatch("action_dim", "--data", f.data, in.data.action_dim(), f.model, da);
  }
  if (in.synthetic.observations.cols != ds) {
    return DimsMismatch("obs_dim", "--synthetic", f.synthetic, in.synthetic.observations.cols,
                        f.model, ds);
  }
  if (in.synthetic.actions.cols != da) {
    return DimsMismatch("action_dim", "--synthetic", f.synthetic, in.synthetic.actions.cols,
                        f.model, da);
  }

  if (spec.env_name.empty()) {
    in.notes.push_back("the checkpoint records no environment: model error skipped");
  } else if (absl::StatusOr<EnvSpec> env = FindEnvSpec(spec.env_name); !env.ok()) {
    in.notes.push_back(absl::StrCat("unknown environment '", spec.env_name,
                                    "' (no simulator for T(s,a)): model error skipped"));
  } else if (ds != env->obs_dim || da != env->action_dim) {
    in.notes.push_back(absl::StrCat(env->name, " has obs_dim ", env->obs_dim, " and action_dim ",
                                    env->action_dim, ", the model ", ds, " and ", da,
                                    ": model error skipped"));
  } else {
    in.env = *env;
  }
  if (!synthetic_env.empty() && synthetic_env != spec.env_name) {
    in.notes.push_back(absl::StrCat("--synthetic was written for '", synthetic_env,
                                    "', the model is for '", spec.env_name, "'"));
  }
  return in;
}

// ---------------------------------------------------------------------------------------------
// --plot

// What plot_trajectories.py draws (its docstring describes the fields).
nlohmann::json PlotPayload(const Inputs& in, const AnalyzeFlags& f) {
  const ModelSpec& spec = in.checkpoint.model->spec();
  nlohmann::json payload;
  payload["env_name"] = spec.env_name;
  payload["direction"] = DirectionName(spec.layout.direction);
  payload["layout"] = nullptr;
  if (in.env.has_value()) {
    absl::StatusOr<MazeLayout> layout = MazeLayout::Parse(in.env->layout);
    if (layout.ok()) {
      nlohmann::json walls = nlohmann::json::array();
      for (int r = 0; r < layout->rows(); ++r) {
        for (int c = 0; c < layout->cols(); ++c) {
          if (layout->IsWall(r, c)) walls.push_back({r, c});
        }
      }
      // Cell (r, c) covers observation x ∈ [r + origin, r + origin + 1), y likewise with c.
      payload["layout"] = {
          {"rows", layout->rows()},
          {"cols", layout->cols()},
          {"walls", walls},
          {"cell_origin", 1.0 - MazeLayout::kBodyOffset - MazeLayout::kWallHalfSize},
          {"goal", {layout->goal().row, layout->goal().col}}};
    }
  }
  Rng rng(MixSeed(f.seed, 3));
  const int64_t n = in.data.size();
  const int64_t stride = std::max<int64_t>(1, (n + kMaxCoveragePoints - 1) / kMaxCoveragePoints);
  nlohmann::json xs = nlohmann::json::array(), ys = nlohmann::json::array();
  for (int64_t t = static_cast<int64_t>(rng.UniformInt(static_cast<uint64_t>(stride))); t < n;
       t += stride) {
    xs.push_back(in.data.observations.at(t, 0));
    ys.push_back(in.data.observations.at(t, 1));
  }
  payload["coverage"] = {{"x", xs}, {"y", ys}};

  std::vector<EpisodeRange> spans = SyntheticTrajectorySpans(in.synthetic);
  const int64_t total = static_cast<int64_t>(spans.size());
  const int64_t shown = std::min<int64_t>(f.plot_trajectories, total);
  for (int64_t i = 0; i < shown; ++i) {  // a seeded uniform sample, in file order
    const int64_t j = i + static_cast<int64_t>(rng.UniformInt(static_cast<uint64_t>(total - i)));
    std::swap(spans[i], spans[j]);
  }
  spans.resize(static_cast<size_t>(shown));
  std::sort(spans.begin(), spans.end(),
            [](const EpisodeRange& a, const EpisodeRange& b) { return a.begin < b.begin; });
  nlohmann::json trajectories = nlohmann::json::array();
  const TransitionBatch& s = in.synthetic;
  for (const EpisodeRange& span : spans) {
    nlohmann::json points = nlohmann::json::array();
    for (int64_t t = span.begin; t < span.end; ++t) {
      points.push_back({s.observations.at(t, 0), s.observations.at(t, 1)});
    }
    points.push_back(
        {s.next_observations.at(span.end - 1, 0), s.next_observations.at(span.end - 1, 1)});
    nlohmann::json s0 = nullptr;  // the conditioning state: last in time for reverse
    if (spec.layout.direction == Direction::kReverse) s0 = span.length();
    if (spec.layout.direction == Direction::kForward) s0 = 0;
    trajectories.push_back({{"points", points}, {"s0", s0}});
  }
  payload["trajectories"] = trajectories;
  payload["title"] = absl::StrFormat(
      "%s, %s: %d synthetic transitions in %d trajectories (%d shown); %d dataset states",
      spec.env_name.empty() ? "env unknown" : spec.env_name, DirectionName(spec.layout.direction),
      s.size(), s.trajectories.empty() ? total : static_cast<int64_t>(s.trajectories.size()), shown,
      n);
  return payload;
}

absl::Status WritePlot(const Inputs& in, const AnalyzeFlags& f) {
  if (in.data.obs_dim() < 2) {
    return UsageError(
        "--plot", absl::StrCat("needs positions (obs_dim >= 2), the data has ", in.data.obs_dim()));
  }
  const std::string json_path = absl::StrCat(f.plot, ".tmp.", ::getpid(), ".json");
  {
    std::ofstream out(json_path, std::ios::trunc);
    out << PlotPayload(in, f).dump();
    if (!out.good()) {
      std::error_code ec;
      fs::remove(json_path, ec);
      return absl::InternalError(absl::StrCat("--plot: cannot write ", json_path));
    }
  }
  const absl::Status plotted = RunPlotScript(kPlotScriptName, kPlotScriptEnv, json_path, f.plot);
  std::error_code ec;
  fs::remove(json_path, ec);
  return plotted;
}

// ---------------------------------------------------------------------------------------------
// Output

template <typename Stats, typename Field>
nlohmann::json OrNull(const std::optional<Stats>& m, Field Stats::*field) {
  return m.has_value() ? nlohmann::json((*m).*field) : nlohmann::json(nullptr);
}

nlohmann::json ReportJson(const AnalysisReport& r, const Inputs& in, const AnalyzeFlags& f) {
  const ModelSpec& spec = in.checkpoint.model->spec();
  nlohmann::json j;
  j["model"] = f.model;
  j["data"] = f.data;
  j["synthetic"] = f.synthetic;
  j["env_name"] = spec.env_name;
  j["direction"] = DirectionName(spec.layout.direction);
  j["synthetic_transitions"] = r.synthetic_transitions;
  j["real_transitions"] = r.real_transitions;
  j["real_transitions_total"] = r.real_transitions_total;
  j["dims"] = r.dim_names;
  j["ks_per_dim"] = r.ks_per_dim;
  j["ks_mean"] = r.ks_mean;
  j["corr_similarity"] = r.corr_similarity;  // NaN (no pair) dumps as null
  j["corr_pairs"] = r.corr_pairs;
  j["model_error_mean"] = OrNull(r.model_error, &ModelErrorStats::mean);
  j["model_error_median"] = OrNull(r.model_error, &ModelErrorStats::median);
  j["model_error_normalized_mean"] = OrNull(r.model_error, &ModelErrorStats::normalized_mean);
  j["model_error_normalized_median"] = OrNull(r.model_error, &ModelErrorStats::normalized_median);
  j["real_model_error_mean"] = OrNull(r.real_model_error, &ModelErrorStats::mean);
  j["real_model_error_normalized_mean"] =
      OrNull(r.real_model_error, &ModelErrorStats::normalized_mean);
  j["mean_step_length"] = OrNull(r.model_error, &ModelErrorStats::mean_step_length);
  j["real_mean_step_length"] = OrNull(r.real_model_error, &ModelErrorStats::mean_step_length);
  j["wall_penetration"] = OrNull(r.model_error, &ModelErrorStats::wall_penetration);
  j["real_wall_penetration"] = OrNull(r.real_model_error, &ModelErrorStats::wall_penetration);
  j["step_length_ratio"] =
      r.model_error.has_value() && r.real_model_error->mean_step_length > 0
          ? nlohmann::json(r.model_error->mean_step_length / r.real_model_error->mean_step_length)
          : nlohmann::json(nullptr);
  if (r.transition_types.has_value()) {
    const TransitionTypeStats& t = *r.transition_types;
    j["transition_types"] = {
        {"in2in", t.in2in}, {"in2out", t.in2out}, {"out2in", t.out2in}, {"out2out", t.out2out}};
    j["states_beyond_dis_m"] = t.states_beyond_dis_m;
  } else {
    j["transition_types"] = nullptr;
    j["states_beyond_dis_m"] = nullptr;
  }
  j["dis_m"] = f.dis_m;
  j["diversity"] = OrNull(r.diversity, &DiversityStats::mean_pairwise_distance);
  j["diversity_pairs"] = OrNull(r.diversity, &DiversityStats::pairs);
  j["trajectories"] = r.trajectories;
  j["mean_length"] = r.mean_length;
  j["length_histogram"] = r.length_histogram;
  j["plot"] = f.plot.empty() ? nlohmann::json(nullptr) : nlohmann::json(f.plot);
  j["notes"] = in.notes;
  return j;
}

void PrintReport(const AnalysisReport& r, const Inputs& in, const AnalyzeFlags& f) {
  const ModelSpec& spec = in.checkpoint.model->spec();
  std::printf(
      "%s: %lld synthetic transitions in %lld trajectories; model %s (%s, %s, horizon "
      "%lld); dataset %s (%lld of %lld transitions used)\n",
      f.synthetic.c_str(), static_cast<long long>(r.synthetic_transitions),
      static_cast<long long>(r.trajectories), f.model.c_str(),
      spec.env_name.empty() ? "env unknown" : spec.env_name.c_str(),
      DirectionName(spec.layout.direction).c_str(), static_cast<long long>(spec.layout.horizon),
      f.data.c_str(), static_cast<long long>(r.real_transitions),
      static_cast<long long>(r.real_transitions_total));
  std::printf("fidelity: KS mean %.4f, correlation similarity %.4f (%lld dimension pairs)\n",
              r.ks_mean, r.corr_similarity, static_cast<long long>(r.corr_pairs));
  std::printf("  KS per dimension:");
  for (size_t k = 0; k < r.ks_per_dim.size(); ++k) {
    std::printf("%s %s %.3f", k == 0 ? "" : ",", r.dim_names[k].c_str(), r.ks_per_dim[k]);
  }
  std::printf("\n");
  if (r.model_error.has_value()) {
    const ModelErrorStats& m = *r.model_error;
    const ModelErrorStats& b = *r.real_model_error;
    std::printf(
        "model error |T(s,a) - s'|^2 (MuJoCo %s, %lld transitions): mean %.4g, median "
        "%.4g; normalised (per-dim std, mean over dims) mean %.4g, median %.4g\n",
        in.env->name.c_str(), static_cast<long long>(m.transitions), m.mean, m.median,
        m.normalized_mean, m.normalized_median);
    std::printf("  dataset baseline (%lld transitions): mean %.3g, normalised mean %.3g\n",
                static_cast<long long>(b.transitions), b.mean, b.normalized_mean);
    if (m.diverged > 0) {
      std::printf("  %lld synthetic (s, a) the simulator could not step (not in the errors)\n",
                  static_cast<long long>(m.diverged));
    }
    const bool maze = in.env->family == EnvFamily::kMaze2d;
    std::printf("step length %s: mean %.4f, dataset %.4f (%.2fx)\n",
                maze ? "|s'_xy - s_xy|" : "|(s' - s)/std|", m.mean_step_length, b.mean_step_length,
                m.mean_step_length / std::max(b.mean_step_length, 1e-12));
    if (maze) {
      std::printf(
          "wall penetration (s or s' > 0.02 inside a wall): %.2f%% of transitions, dataset "
          "%.2f%%\n",
          100 * m.wall_penetration, 100 * b.wall_penetration);
    }
  } else {
    std::printf("model error: skipped\n");
  }
  if (r.transition_types.has_value()) {
    const TransitionTypeStats& t = *r.transition_types;
    std::printf(
        "transition types (in = d <= 1): In2In %.1f%%, In2Out %.1f%%, Out2In %.1f%%, "
        "Out2Out %.1f%%; states with d > %.2g: %.2f%% of %lld\n",
        100 * t.in2in, 100 * t.in2out, 100 * t.out2in, 100 * t.out2out, f.dis_m,
        100 * t.states_beyond_dis_m, static_cast<long long>(t.states));
  } else {
    std::printf("transition types: skipped\n");
  }
  if (r.diversity.has_value()) {
    std::printf(
        "diversity (one initial state's trajectories): mean pairwise distance %.4f "
        "(normalised RMS, %lld pairs in %lld groups)\n",
        r.diversity->mean_pairwise_distance, static_cast<long long>(r.diversity->pairs),
        static_cast<long long>(r.diversity->groups));
  } else {
    std::printf("diversity: skipped (no two trajectories share an initial state)\n");
  }
  std::printf("trajectory lengths: mean %.2f over %lld trajectories\n", r.mean_length,
              static_cast<long long>(r.trajectories));
  int64_t most = 0;
  for (int64_t c : r.length_histogram) most = std::max(most, c);
  for (size_t l = 0; l < r.length_histogram.size(); ++l) {
    const int64_t c = r.length_histogram[l];
    if (c == 0) continue;
    const int bar = static_cast<int>((40 * c + most - 1) / std::max<int64_t>(most, 1));
    std::printf("  %4zu %8lld %s\n", l, static_cast<long long>(c), std::string(bar, '#').c_str());
  }
  if (!f.plot.empty()) std::printf("wrote %s\n", f.plot.c_str());
  for (const std::string& note : in.notes) std::printf("note: %s\n", note.c_str());
}

absl::Status RunAnalyze(const AnalyzeFlags& f) {
  if (f.plot_trajectories < 1) {
    return UsageError("--plot-trajectories",
                      absl::StrCat("must be >= 1, got ", f.plot_trajectories));
  }
  if (f.max_real_transitions < 1) {
    return UsageError("--max-real-transitions",
                      absl::StrCat("must be >= 1, got ", f.max_real_transitions));
  }
  if (!(f.dis_m > 0)) return UsageError("--dis-m", absl::StrCat("must be > 0, got ", f.dis_m));
  if (!f.plot.empty()) RTDIFF_RETURN_IF_ERROR(CheckOutputPathWritable("--plot", f.plot));

  RTDIFF_ASSIGN_OR_RETURN(const Inputs in, LoadInputs(f));
  AnalysisOptions options;
  options.seed = f.seed;
  options.max_real_transitions = f.max_real_transitions;
  options.dis_m = f.dis_m;
  RTDIFF_ASSIGN_OR_RETURN(const AnalysisReport report,
                          AnalyzeSynthesis(in.data, in.synthetic, in.detector.get(),
                                           in.env.has_value() ? &*in.env : nullptr, options));
  if (!f.plot.empty()) RTDIFF_RETURN_IF_ERROR(WritePlot(in, f));
  PrintReport(report, in, f);
  if (f.json) std::printf("%s\n", ReportJson(report, in, f).dump().c_str());
  return absl::OkStatus();
}

}  // namespace

void RegisterAnalyzeCommand(CLI::App& app, int* exit_code) {
  auto f = std::make_shared<AnalyzeFlags>();
  CLI::App* cmd = app.add_subcommand(
      "analyze", "Judge synthetic transitions: fidelity, model error, transition types, lengths");
  cmd->add_option("--model", f->model, "Checkpoint directory the synthetic file came from")
      ->required();
  cmd->add_option("--data", f->data,
                  "The dataset the model was trained on (D4RL HDF5, Minari or .npz)")
      ->required();
  cmd->add_option("--synthetic", f->synthetic,
                  "Synthetic transitions: rtdiff synthesize --out (HDF5, Minari or .npz) or any "
                  "dataset with next observations")
      ->required();
  cmd->add_flag("--json", f->json, "Also print one JSON object on the last line");
  cmd->add_option("--plot", f->plot, "Draw sample trajectories over the maze map to this PNG");
  cmd->add_option("--plot-trajectories", f->plot_trajectories, "Trajectories drawn by --plot")
      ->default_val(30);
  cmd->add_option("--seed", f->seed, "Seeds the subsamples and the plotted sample")->default_val(0);
  cmd->add_option("--max-real-transitions", f->max_real_transitions,
                  "Dataset transitions compared (a uniform subsample)")
      ->default_val(200000);
  cmd->add_option("--dis-m", f->dis_m, "Report the share of states with d > this")
      ->default_val(f->dis_m);
  cmd->callback([f, exit_code] { *exit_code = ReportAndExitCode(RunAnalyze(*f)); });
}

}  // namespace rtdiff::cli
