#include "common/ood/ood_detector.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/doc_fields.h"
#include "common/base/durable_file.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"

namespace rtdiff {
namespace {

using json = nlohmann::json;

constexpr char kFormatTag[] = "rtdiff-ood-detector";
constexpr int kFormatVersion = 1;
// Rows scored per block, bounding the [dim, rows] work matrix.
constexpr int64_t kScoreBlockRows = 8192;
constexpr int64_t kMaxDim = 1 << 16;
constexpr int64_t kMaxClusters = 1 << 20;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

absl::Status ValidateOptions(const OodOptions& o, int64_t states) {
  auto bad = [](const std::string& field, const std::string& rule, const auto& value) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be ", rule, ", got ", value));
  };
  const std::vector<std::string> kinds = StateFeatureKinds();
  if (std::find(kinds.begin(), kinds.end(), o.features) == kinds.end()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "features must be one of ", absl::StrJoin(kinds, ", "), "; got '", o.features, "'"));
  }
  if (o.clusters < 1) return bad("clusters", ">= 1", o.clusters);
  if (o.clusters > states) {
    return bad("clusters", absl::StrCat("<= the number of dataset states (", states, ")"),
               o.clusters);
  }
  if (!(o.shrinkage >= 0 && o.shrinkage <= 1)) return bad("shrinkage", "in [0, 1]", o.shrinkage);
  if (o.max_fit_states < o.clusters) {
    return bad("max_fit_states", absl::StrCat(">= clusters (", o.clusters, ")"), o.max_fit_states);
  }
  if (o.encoder_steps < 1) return bad("encoder_steps", ">= 1", o.encoder_steps);
  if (o.kmeans_iterations < 1) return bad("kmeans_iterations", ">= 1", o.kmeans_iterations);
  return absl::OkStatus();
}

// `count` distinct row indices of [0, n) drawn uniformly (partial Fisher–Yates), sorted.
std::vector<int64_t> SubsampleRows(int64_t n, int64_t count, Rng& rng) {
  std::vector<int64_t> rows(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) rows[i] = i;
  if (count >= n) return rows;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t j = i + static_cast<int64_t>(rng.UniformInt(static_cast<uint64_t>(n - i)));
    std::swap(rows[i], rows[j]);
  }
  rows.resize(static_cast<size_t>(count));
  std::sort(rows.begin(), rows.end());
  return rows;
}

// Renumbers `assignment` to skip clusters with no member; returns the new cluster count.
int CompactAssignment(int clusters, std::vector<int>* assignment) {
  std::vector<int64_t> counts(static_cast<size_t>(clusters), 0);
  for (int a : *assignment) ++counts[a];
  std::vector<int> new_index(static_cast<size_t>(clusters), -1);
  int kept = 0;
  for (int m = 0; m < clusters; ++m) {
    if (counts[m] > 0) new_index[m] = kept++;
  }
  for (int& a : *assignment) a = new_index[a];
  return kept;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// ClusterMahalanobis

absl::StatusOr<ClusterMahalanobis> ClusterMahalanobis::Fit(const RowMatrixXd& features,
                                                           const std::vector<int>& assignment,
                                                           int clusters, double shrinkage) {
  const int64_t n = features.rows();
  const int64_t dim = features.cols();
  if (static_cast<int64_t>(assignment.size()) != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("assignment has ", assignment.size(), " entries for ", n, " feature rows"));
  }
  if (clusters < 1 || dim < 1) {
    return absl::InvalidArgumentError("clusters and the feature dimension must be >= 1");
  }
  if (!(shrinkage >= 0 && shrinkage <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("shrinkage must be in [0, 1], got ", shrinkage));
  }
  std::vector<std::vector<int64_t>> members(static_cast<size_t>(clusters));
  for (int64_t i = 0; i < n; ++i) {
    const int a = assignment[i];
    if (a < 0 || a >= clusters) {
      return absl::InvalidArgumentError(
          absl::StrCat("assignment[", i, "] = ", a, " is outside [0, ", clusters, ")"));
    }
    members[a].push_back(i);
  }
  RowMatrixXd means(clusters, dim);
  std::vector<Eigen::MatrixXd> covariances;
  for (int m = 0; m < clusters; ++m) {
    const int64_t count = static_cast<int64_t>(members[m].size());
    if (count == 0) return absl::InvalidArgumentError(absl::StrCat("cluster ", m, " is empty"));
    Eigen::MatrixXd x(count, dim);
    for (int64_t r = 0; r < count; ++r) x.row(r) = features.row(members[m][r]);
    const Eigen::RowVectorXd mean = x.colwise().mean();
    x.rowwise() -= mean;
    Eigen::MatrixXd s = (x.transpose() * x) / static_cast<double>(count);
    s = 0.5 * (s + s.transpose());  // exactly symmetric
    const double average_variance = s.trace() / static_cast<double>(dim);
    Eigen::MatrixXd sigma = (1.0 - shrinkage) * s;
    sigma.diagonal().array() += shrinkage * average_variance + kCovarianceJitter;
    means.row(m) = mean;
    covariances.push_back(std::move(sigma));
  }
  return FromMoments(means, covariances);
}

absl::StatusOr<ClusterMahalanobis> ClusterMahalanobis::FromMoments(
    const RowMatrixXd& means, const std::vector<Eigen::MatrixXd>& covariances) {
  const int64_t k = means.rows();
  const int64_t dim = means.cols();
  if (k < 1 || dim < 1) return absl::InvalidArgumentError("means must be non-empty");
  if (static_cast<int64_t>(covariances.size()) != k) {
    return absl::InvalidArgumentError(
        absl::StrCat(covariances.size(), " covariances for ", k, " means"));
  }
  if (!means.allFinite()) return absl::InvalidArgumentError("means must be finite");
  ClusterMahalanobis model;
  model.means_ = means;
  model.covariances_ = covariances;
  for (int64_t m = 0; m < k; ++m) {
    const Eigen::MatrixXd& sigma = covariances[m];
    if (sigma.rows() != dim || sigma.cols() != dim) {
      return absl::InvalidArgumentError(absl::StrCat("cluster ", m, ": covariance is ",
                                                     sigma.rows(), "x", sigma.cols(), ", expected ",
                                                     dim, "x", dim));
    }
    if (!sigma.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("cluster ", m, ": covariance not finite"));
    }
    const double scale = std::max(1.0, sigma.cwiseAbs().maxCoeff());
    if ((sigma - sigma.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale) {
      return absl::InvalidArgumentError(
          absl::StrCat("cluster ", m, ": covariance is not symmetric"));
    }
    Eigen::LLT<Eigen::MatrixXd> llt(sigma);
    if (llt.info() != Eigen::Success || !(llt.matrixLLT().diagonal().array() > 0).all()) {
      return absl::InvalidArgumentError(
          absl::StrCat("cluster ", m, ": covariance is not positive definite"));
    }
    model.factors_.push_back(std::move(llt));
  }
  return model;
}

Eigen::VectorXd ClusterMahalanobis::MinDistance(const RowMatrixXd& features) const {
  const int64_t rows = features.rows();
  Eigen::VectorXd best = Eigen::VectorXd::Constant(rows, std::numeric_limits<double>::infinity());
  Eigen::MatrixXd diff;  // [dim, block rows], column-major: one right-hand side per column
  for (int64_t begin = 0; begin < rows; begin += kScoreBlockRows) {
    const int64_t n = std::min(kScoreBlockRows, rows - begin);
    for (int m = 0; m < clusters(); ++m) {
      diff = (features.middleRows(begin, n).rowwise() - means_.row(m)).transpose();
      // ‖L⁻¹(f − μ)‖² = (f − μ)ᵀ Σ⁻¹ (f − μ), with Σ = L Lᵀ.
      factors_[m].matrixL().solveInPlace(diff);
      const Eigen::RowVectorXd d2 = diff.colwise().squaredNorm();
      for (int64_t r = 0; r < n; ++r) best[begin + r] = std::min(best[begin + r], d2[r]);
    }
  }
  return best.cwiseSqrt();
}

// ---------------------------------------------------------------------------------------------
// OodDetector

OodDetector::OodDetector(std::unique_ptr<StateFeatureMap> features, ClusterMahalanobis model,
                         std::vector<int64_t> cluster_sizes, double shrinkage, double max_distance,
                         int64_t fit_states)
    : features_(std::move(features)),
      model_(std::move(model)),
      cluster_sizes_(std::move(cluster_sizes)),
      shrinkage_(shrinkage),
      max_distance_(max_distance),
      fit_states_(fit_states) {}

absl::StatusOr<std::unique_ptr<OodDetector>> OodDetector::Fit(const Dataset& dataset,
                                                              const OodOptions& options,
                                                              OodFitSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  RTDIFF_RETURN_IF_ERROR(ValidateOptions(options, dataset.size()));
  RTDIFF_RETURN_IF_ERROR(ValidateDataset(dataset, "dataset"));
  const int64_t n = dataset.size();

  StateFeatureOptions feature_options;
  feature_options.kind = options.features;
  feature_options.seed = MixSeed(options.seed, 0);
  feature_options.encoder_steps = options.encoder_steps;
  StateFeatureFitSummary feature_summary;
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<StateFeatureMap> features,
                          FitStateFeatureMap(dataset, feature_options, &feature_summary));
  const RowMatrixXd f = features->Features(dataset.observations);

  Rng subsample_rng(MixSeed(options.seed, 1));
  const std::vector<int64_t> rows = SubsampleRows(n, options.max_fit_states, subsample_rng);
  RowMatrixXd subsample(static_cast<int64_t>(rows.size()), f.cols());
  for (size_t i = 0; i < rows.size(); ++i) subsample.row(i) = f.row(rows[i]);
  KMeansOptions kmeans_options;
  kmeans_options.clusters = options.clusters;
  kmeans_options.max_iterations = options.kmeans_iterations;
  kmeans_options.seed = MixSeed(options.seed, 2);
  RTDIFF_ASSIGN_OR_RETURN(const KMeansResult kmeans, KMeans(subsample, kmeans_options));

  // Every state joins its nearest centre; the moments use them all.
  std::vector<int> assignment;
  std::vector<double> unused_d2;
  AssignToNearest(f, kmeans.centers, &assignment, &unused_d2);
  const int clusters = CompactAssignment(static_cast<int>(kmeans.centers.rows()), &assignment);
  RTDIFF_ASSIGN_OR_RETURN(ClusterMahalanobis model,
                          ClusterMahalanobis::Fit(f, assignment, clusters, options.shrinkage));
  std::vector<int64_t> sizes(static_cast<size_t>(clusters), 0);
  for (int a : assignment) ++sizes[a];

  const Eigen::VectorXd d = model.MinDistance(f);
  double max_distance = d.maxCoeff();
  // Only when every state sits on its cluster's mean: keep d(D) = 0 and anything else huge.
  if (!(max_distance > 0)) max_distance = std::numeric_limits<double>::min();

  if (summary != nullptr) {
    summary->states = n;
    summary->kmeans_states = subsample.rows();
    summary->kmeans_iterations = kmeans.iterations;
    summary->kmeans_converged = kmeans.converged;
    summary->encoder_seconds = feature_summary.encoder_seconds;
    summary->total_seconds = SecondsSince(start);
  }
  return std::unique_ptr<OodDetector>(new OodDetector(
      std::move(features), std::move(model), std::move(sizes), options.shrinkage, max_distance, n));
}

Eigen::VectorXd OodDetector::DistanceOfRows(const float* states, int64_t rows) const {
  const RowMatrixXd f = features_->Features(states, rows);
  Eigen::VectorXd d = model_.MinDistance(f);
  for (int64_t r = 0; r < rows; ++r) {
    if (!std::isfinite(d[r]) || !f.row(r).allFinite()) {
      d[r] = std::numeric_limits<double>::infinity();
    }
  }
  return d;
}

std::vector<double> OodDetector::Distance(const FloatMatrix& states) const {
  if (states.cols != obs_dim()) {
    return std::vector<double>(static_cast<size_t>(states.rows),
                               std::numeric_limits<double>::infinity());
  }
  const Eigen::VectorXd d = DistanceOfRows(states.data.data(), states.rows);
  return std::vector<double>(d.data(), d.data() + d.size());
}

std::vector<double> OodDetector::NormalizedDistance(const FloatMatrix& states) const {
  std::vector<double> d = Distance(states);
  for (double& x : d) x /= max_distance_;
  return d;
}

double OodDetector::NormalizedDistance(const float* state) const {
  return DistanceOfRows(state, 1)[0] / max_distance_;
}

std::string OodDetector::Serialize() const {
  const int64_t k = model_.clusters();
  const int64_t dim = model_.dim();
  std::vector<double> means, covariances;
  means.reserve(static_cast<size_t>(k * dim));
  covariances.reserve(static_cast<size_t>(k * dim * dim));
  for (int64_t m = 0; m < k; ++m) {
    for (int64_t c = 0; c < dim; ++c) means.push_back(model_.means()(m, c));
    const Eigen::MatrixXd& sigma = model_.covariances()[m];
    for (int64_t r = 0; r < dim; ++r) {
      for (int64_t c = 0; c < dim; ++c) covariances.push_back(sigma(r, c));
    }
  }
  const std::string feature_bytes = features_->Serialize();
  const json doc = {{"format", kFormatTag},
                    {"version", kFormatVersion},
                    {"obs_dim", obs_dim()},
                    {"feature_kind", feature_kind()},
                    {"feature_dim", dim},
                    {"clusters", k},
                    {"shrinkage", shrinkage_},
                    {"max_distance", max_distance_},
                    {"fit_states", fit_states_},
                    {"feature_map", json::binary(std::vector<uint8_t>(feature_bytes.begin(),
                                                                      feature_bytes.end()))},
                    {"cluster_size", cluster_sizes_},
                    {"cluster_mean", means},
                    {"cluster_covariance", covariances}};
  const std::vector<uint8_t> bytes = json::to_cbor(doc);
  return std::string(bytes.begin(), bytes.end());
}

absl::Status OodDetector::Save(const std::string& path) const {
  return WriteFileDurably(path, Serialize());
}

absl::StatusOr<std::unique_ptr<OodDetector>> OodDetector::Load(const std::string& path,
                                                               int64_t obs_dim) {
  RTDIFF_ASSIGN_OR_RETURN(const std::string bytes, ReadFileBytes(path));
  return Deserialize(bytes, path, obs_dim);
}

absl::StatusOr<std::unique_ptr<OodDetector>> OodDetector::Deserialize(const std::string& bytes,
                                                                      const std::string& source,
                                                                      int64_t obs_dim) {
  absl::StatusOr<json> parsed = ParseCbor(bytes, source);
  if (!parsed.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat(parsed.status().message(), " (not an rtdiff OOD detector file)"));
  }
  const json doc = *std::move(parsed);
  const DocFields r(source, doc);
  if (!doc.is_object()) {
    return absl::FailedPreconditionError(
        absl::StrCat(source, ": not an rtdiff OOD detector file (not a CBOR map)"));
  }
  RTDIFF_RETURN_IF_ERROR(r.ExpectFormat(kFormatTag, kFormatVersion));
  RTDIFF_ASSIGN_OR_RETURN(const int64_t file_obs_dim, r.Int("obs_dim", 1, kMaxDim));
  if (file_obs_dim != obs_dim) {
    return r.FieldError("obs_dim", absl::StrCat("the detector scores states of dim ", file_obs_dim,
                                                ", expected ", obs_dim));
  }
  RTDIFF_ASSIGN_OR_RETURN(const std::string kind, r.String("feature_kind"));
  RTDIFF_ASSIGN_OR_RETURN(const int64_t dim, r.Int("feature_dim", 1, kMaxDim));
  RTDIFF_ASSIGN_OR_RETURN(const int64_t k, r.Int("clusters", 1, kMaxClusters));
  RTDIFF_ASSIGN_OR_RETURN(const double shrinkage, r.Number("shrinkage"));
  if (!(shrinkage >= 0 && shrinkage <= 1)) return r.FieldError("shrinkage", "outside [0, 1]");
  RTDIFF_ASSIGN_OR_RETURN(const double max_distance, r.Number("max_distance"));
  if (!(max_distance > 0)) return r.FieldError("max_distance", "must be > 0");
  RTDIFF_ASSIGN_OR_RETURN(const int64_t fit_states,
                          r.Int("fit_states", 1, std::numeric_limits<int64_t>::max()));

  RTDIFF_ASSIGN_OR_RETURN(const std::string feature_bytes, r.Bytes("feature_map"));
  RTDIFF_ASSIGN_OR_RETURN(
      std::unique_ptr<StateFeatureMap> features,
      DeserializeStateFeatureMap(feature_bytes, absl::StrCat(source, ": feature_map")));
  if (features->kind() != kind) {
    return r.FieldError("feature_kind", absl::StrCat("'", kind, "' but the feature map is '",
                                                     features->kind(), "'"));
  }
  if (features->obs_dim() != obs_dim || features->feature_dim() != dim) {
    return r.FieldError(
        "feature_dim",
        absl::StrCat(dim, " (obs_dim ", obs_dim, ") but the feature map has ",
                     features->feature_dim(), " (obs_dim ", features->obs_dim(), ")"));
  }

  // The covariances alone are k·dim² numbers: refuse sizes no real file has before allocating.
  if (k * dim * dim > (int64_t{1} << 28)) {
    return r.FieldError("clusters",
                        absl::StrCat(k, " clusters of dim ", dim, " is implausibly large"));
  }
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<double> sizes, r.Numbers<double>("cluster_size", k));
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<double> means,
                          r.Numbers<double>("cluster_mean", k * dim));
  RTDIFF_ASSIGN_OR_RETURN(const std::vector<double> covariances,
                          r.Numbers<double>("cluster_covariance", k * dim * dim));
  std::vector<int64_t> cluster_sizes;
  for (double s : sizes) {
    if (!(s >= 1) || s != std::floor(s)) return r.FieldError("cluster_size", "sizes must be >= 1");
    cluster_sizes.push_back(static_cast<int64_t>(s));
  }
  const RowMatrixXd mean_matrix = Eigen::Map<const RowMatrixXd>(means.data(), k, dim);
  std::vector<Eigen::MatrixXd> sigmas;
  for (int64_t m = 0; m < k; ++m) {
    sigmas.push_back(Eigen::Map<const RowMatrixXd>(covariances.data() + m * dim * dim, dim, dim));
  }
  auto model = ClusterMahalanobis::FromMoments(mean_matrix, sigmas);
  if (!model.ok()) return r.FieldError("cluster_covariance", std::string(model.status().message()));
  return std::unique_ptr<OodDetector>(new OodDetector(std::move(features), *std::move(model),
                                                      std::move(cluster_sizes), shrinkage,
                                                      max_distance, fit_states));
}

}  // namespace rtdiff
