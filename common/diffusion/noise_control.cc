#include "common/diffusion/noise_control.h"

#include <cmath>
#include <vector>

namespace rtdiff {
namespace {

std::vector<double> RowSum(const FloatMatrix& m, int64_t first, int64_t count) {
  std::vector<double> sum(static_cast<size_t>(m.cols), 0.0);
  for (int64_t r = first; r < first + count; ++r) {
    const float* row = m.row(r);
    for (int64_t c = 0; c < m.cols; ++c) sum[c] += row[c];
  }
  return sum;
}

double Energy(const std::vector<double>& sum, int64_t count, int64_t dim) {
  double sq = 0;
  for (double s : sum) sq += s * s;
  return sq / static_cast<double>(count * dim);
}

}  // namespace

double SumEnergy(const FloatMatrix& noises, int64_t first_row, int64_t count) {
  if (count <= 0 || noises.cols == 0) return 0.0;
  return Energy(RowSum(noises, first_row, count), count, noises.cols);
}

NoiseControlReport ControlNoiseGroup(FloatMatrix& noises, int64_t first_row, int64_t count,
                                     const NoiseControlOptions& options) {
  if (count <= 0 || noises.cols == 0) return {};
  return ControlNoiseRows(noises.row(first_row), count, noises.cols, options);
}

NoiseControlReport ControlNoiseRows(float* rows, int64_t count, int64_t dim,
                                    const NoiseControlOptions& options) {
  NoiseControlReport report;
  if (count <= 0 || dim == 0) return report;
  std::vector<double> norms(static_cast<size_t>(count));
  // Work in double; write back once.
  std::vector<double> x(static_cast<size_t>(count * dim));
  for (int64_t i = 0; i < count; ++i) {
    const float* row = rows + i * dim;
    double sq = 0;
    for (int64_t c = 0; c < dim; ++c) {
      x[i * dim + c] = row[c];
      sq += static_cast<double>(row[c]) * row[c];
    }
    norms[i] = std::sqrt(sq);
  }
  auto energy = [&] {
    std::vector<double> sum(static_cast<size_t>(dim), 0.0);
    for (int64_t i = 0; i < count; ++i) {
      for (int64_t c = 0; c < dim; ++c) sum[c] += x[i * dim + c];
    }
    return std::make_pair(Energy(sum, count, dim), sum);
  };
  auto [e, sum] = energy();
  report.sum_energy_before = e;
  if (count >= 2) {
    while (e >= options.tolerance && report.iterations < options.max_iterations) {
      ++report.iterations;
      for (int64_t i = 0; i < count; ++i) {
        double sq = 0;
        for (int64_t c = 0; c < dim; ++c) {
          double& v = x[i * dim + c];
          v -= sum[c] / static_cast<double>(count);
          sq += v * v;
        }
        const double scale = sq > 0 ? norms[i] / std::sqrt(sq) : 0.0;
        for (int64_t c = 0; c < dim; ++c) x[i * dim + c] *= scale;
      }
      std::tie(e, sum) = energy();
    }
  }
  report.sum_energy_after = e;
  for (int64_t i = 0; i < count; ++i) {
    float* row = rows + i * dim;
    for (int64_t c = 0; c < dim; ++c) row[c] = static_cast<float>(x[i * dim + c]);
  }
  return report;
}

}  // namespace rtdiff
