// Small statistics used to judge generated data: Kolmogorov–Smirnov statistics and p-values.
//
// Thread-safety: pure functions.
#ifndef RTDIFF_COMMON_BASE_STATISTICS_H_
#define RTDIFF_COMMON_BASE_STATISTICS_H_

#include <vector>

namespace rtdiff {

// Two-sample KS statistic sup_x |F_a(x) − F_b(x)|; 1 when either sample is empty.
double KsStatistic(std::vector<double> a, std::vector<double> b);

// One-sample KS statistic of `a` against the standard normal CDF.
double KsStatisticVsStandardNormal(std::vector<double> a);

// Asymptotic p-value of a KS statistic d for effective sample size n (Kolmogorov distribution,
// with Stephens' small-sample correction). For two samples use n = na·nb / (na + nb).
double KsPValue(double d, double n);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_STATISTICS_H_
