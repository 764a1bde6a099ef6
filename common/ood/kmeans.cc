#include "common/ood/kmeans.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"

namespace rtdiff {
namespace {

// Points per block of the blocked distance computation (keeps the [block, k] product small).
constexpr int64_t kAssignBlockRows = 4096;

// k-means++: the first centre uniformly, each next one with probability proportional to the
// squared distance to the nearest centre so far; stops early when that distance is 0 everywhere.
RowMatrixXd SeedPlusPlus(const RowMatrixXd& points, int k, Rng& rng) {
  const int64_t n = points.rows();
  std::vector<int64_t> chosen;
  chosen.push_back(static_cast<int64_t>(rng.UniformInt(static_cast<uint64_t>(n))));
  std::vector<double> d2(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) d2[i] = (points.row(i) - points.row(chosen[0])).squaredNorm();
  while (static_cast<int>(chosen.size()) < k) {
    double total = 0;
    for (double v : d2) total += v;
    if (!(total > 0)) break;  // every point coincides with a centre: fewer distinct points than k
    const double target = rng.Uniform() * total;
    int64_t pick = -1;
    double cumulative = 0;
    for (int64_t i = 0; i < n; ++i) {
      if (d2[i] <= 0) continue;
      pick = i;  // the last positive-weight row, should rounding leave `target` unreached
      cumulative += d2[i];
      if (cumulative > target) break;
    }
    chosen.push_back(pick);
    for (int64_t i = 0; i < n; ++i) {
      d2[i] = std::min(d2[i], (points.row(i) - points.row(pick)).squaredNorm());
    }
  }
  RowMatrixXd centers(static_cast<int64_t>(chosen.size()), points.cols());
  for (size_t j = 0; j < chosen.size(); ++j) centers.row(j) = points.row(chosen[j]);
  return centers;
}

// Removes the centres with no points and renumbers `assignment` to match.
void DropEmptyCenters(RowMatrixXd* centers, std::vector<int>* assignment) {
  const int64_t k = centers->rows();
  std::vector<int64_t> counts(static_cast<size_t>(k), 0);
  for (int a : *assignment) ++counts[a];
  std::vector<int> new_index(static_cast<size_t>(k), -1);
  int kept = 0;
  for (int64_t j = 0; j < k; ++j) {
    if (counts[j] > 0) new_index[j] = kept++;
  }
  if (kept == k) return;
  RowMatrixXd compact(kept, centers->cols());
  for (int64_t j = 0; j < k; ++j) {
    if (new_index[j] >= 0) compact.row(new_index[j]) = centers->row(j);
  }
  *centers = std::move(compact);
  for (int& a : *assignment) a = new_index[a];
}

}  // namespace

void AssignToNearest(const RowMatrixXd& points, const RowMatrixXd& centers,
                     std::vector<int>* assignment, std::vector<double>* squared_distance) {
  const int64_t n = points.rows();
  const int64_t k = centers.rows();
  assignment->assign(static_cast<size_t>(n), 0);
  squared_distance->assign(static_cast<size_t>(n), 0.0);
  const Eigen::VectorXd center_norms = centers.rowwise().squaredNorm();
  RowMatrixXd cross;
  for (int64_t begin = 0; begin < n; begin += kAssignBlockRows) {
    const int64_t rows = std::min(kAssignBlockRows, n - begin);
    const auto block = points.middleRows(begin, rows);
    // ‖x − c‖² = ‖x‖² − 2 x·c + ‖c‖²; ‖x‖² is the same for every centre, so it is left out of
    // the argmin. The winner's distance is then computed directly, so it is exact (0 for a point
    // on its centre).
    cross.noalias() = block * centers.transpose();
    for (int64_t r = 0; r < rows; ++r) {
      int best = 0;
      double best_score = std::numeric_limits<double>::infinity();
      for (int64_t j = 0; j < k; ++j) {
        const double score = center_norms[j] - 2.0 * cross(r, j);
        if (score < best_score) {
          best_score = score;
          best = static_cast<int>(j);
        }
      }
      (*assignment)[begin + r] = best;
      (*squared_distance)[begin + r] = (block.row(r) - centers.row(best)).squaredNorm();
    }
  }
}

absl::StatusOr<KMeansResult> KMeans(const RowMatrixXd& points, const KMeansOptions& options) {
  if (points.rows() == 0 || points.cols() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("points must be non-empty, got ", points.rows(), " x ", points.cols()));
  }
  if (options.clusters < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("clusters must be >= 1, got ", options.clusters));
  }
  if (options.max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_iterations must be >= 1, got ", options.max_iterations));
  }
  if (!points.allFinite()) {
    return absl::InvalidArgumentError("points must be finite (found NaN or Inf)");
  }
  const int64_t n = points.rows();
  const int64_t dim = points.cols();
  Rng rng(options.seed);

  KMeansResult result;
  result.centers = SeedPlusPlus(points, options.clusters, rng);
  std::vector<double> d2;
  AssignToNearest(points, result.centers, &result.assignment, &d2);

  std::vector<int> next_assignment;
  for (int iteration = 1; iteration <= options.max_iterations; ++iteration) {
    result.iterations = iteration;
    const int64_t k = result.centers.rows();
    RowMatrixXd sums = RowMatrixXd::Zero(k, dim);
    std::vector<int64_t> counts(static_cast<size_t>(k), 0);
    for (int64_t i = 0; i < n; ++i) {
      sums.row(result.assignment[i]) += points.row(i);
      ++counts[result.assignment[i]];
    }
    bool structure_changed = false;
    std::vector<bool> dropped(static_cast<size_t>(k), false);
    for (int64_t j = 0; j < k; ++j) {
      if (counts[j] > 0) {
        result.centers.row(j) = sums.row(j) / static_cast<double>(counts[j]);
        continue;
      }
      // Empty cluster: re-seed it with the worst-fitted point, or drop it if none is off-centre.
      structure_changed = true;
      const auto farthest = std::max_element(d2.begin(), d2.end());
      if (*farthest > 0) {
        result.centers.row(j) = points.row(farthest - d2.begin());
        *farthest = 0;  // a second empty cluster takes the next-worst point
      } else {
        dropped[j] = true;
      }
    }
    if (structure_changed) {
      RowMatrixXd kept(k - std::count(dropped.begin(), dropped.end(), true), dim);
      for (int64_t j = 0, r = 0; j < k; ++j) {
        if (!dropped[j]) kept.row(r++) = result.centers.row(j);
      }
      result.centers = std::move(kept);
    }
    AssignToNearest(points, result.centers, &next_assignment, &d2);
    const bool changed = structure_changed || next_assignment != result.assignment;
    result.assignment.swap(next_assignment);
    if (!changed) {
      result.converged = true;
      break;
    }
  }

  DropEmptyCenters(&result.centers, &result.assignment);
  result.sizes.assign(static_cast<size_t>(result.centers.rows()), 0);
  for (int a : result.assignment) ++result.sizes[a];
  result.inertia = 0;
  for (double v : d2) result.inertia += v;
  return result;
}

}  // namespace rtdiff
