#include "common/ood/kmeans.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <set>

#include "common/base/rng.h"

namespace rtdiff {
namespace {

// `per_blob` points around each row of `centers`, N(0, sigma²) per coordinate, blob by blob.
RowMatrixXd Blobs(const RowMatrixXd& centers, int per_blob, double sigma, uint64_t seed) {
  Rng rng(seed);
  RowMatrixXd points(centers.rows() * per_blob, centers.cols());
  for (int64_t b = 0; b < centers.rows(); ++b) {
    for (int i = 0; i < per_blob; ++i) {
      for (int64_t c = 0; c < centers.cols(); ++c) {
        points(b * per_blob + i, c) = centers(b, c) + sigma * rng.Normal();
      }
    }
  }
  return points;
}

RowMatrixXd FourCorners() {
  RowMatrixXd c(4, 3);
  c << 0, 0, 0,  //
      10, 0, 0,  //
      0, 10, 0,  //
      0, 0, 10;
  return c;
}

class KMeansTest : public ::testing::Test {};

TEST_F(KMeansTest, RecoversWellSeparatedClusters) {
  const RowMatrixXd truth = FourCorners();
  const int per_blob = 250;
  const RowMatrixXd points = Blobs(truth, per_blob, 0.3, 7);
  KMeansOptions options;
  options.clusters = 4;
  options.seed = 11;
  auto result = KMeans(points, options);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->centers.rows(), 4);
  EXPECT_TRUE(result->converged);
  // Every blob lands in one cluster of its own.
  std::set<int> used;
  for (int b = 0; b < 4; ++b) {
    const int label = result->assignment[b * per_blob];
    for (int i = 0; i < per_blob; ++i) ASSERT_EQ(result->assignment[b * per_blob + i], label);
    used.insert(label);
    EXPECT_EQ(result->sizes[label], per_blob);
    // The centre is the blob's mean: within a few standard errors (0.3/√250 ≈ 0.02).
    EXPECT_LT((result->centers.row(label) - truth.row(b)).norm(), 0.1);
  }
  EXPECT_EQ(used.size(), 4u);
  // Inertia ≈ N · dim · σ².
  EXPECT_NEAR(result->inertia / (points.rows() * 3 * 0.09), 1.0, 0.1);
}

TEST_F(KMeansTest, SameSeedGivesIdenticalResult) {
  const RowMatrixXd points = Blobs(FourCorners(), 200, 2.0, 3);  // overlapping blobs
  KMeansOptions options;
  options.clusters = 6;
  options.seed = 42;
  auto a = KMeans(points, options);
  auto b = KMeans(points, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->centers, b->centers);
  EXPECT_EQ(a->assignment, b->assignment);
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_EQ(a->inertia, b->inertia);
  options.seed = 43;
  auto c = KMeans(points, options);
  ASSERT_TRUE(c.ok());
  EXPECT_NE(a->centers, c->centers);  // the seed does drive the initialisation
}

TEST_F(KMeansTest, FewerDistinctPointsThanClustersGivesOneCentrePerDistinctPoint) {
  // Three distinct points, each repeated: asking for 5 (or more than the rows) gives 3 centres.
  RowMatrixXd points(9, 2);
  for (int i = 0; i < 9; ++i) points.row(i) << (i % 3), 2.0 * (i % 3);
  for (int k : {5, 20}) {
    KMeansOptions options;
    options.clusters = k;
    auto result = KMeans(points, options);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_EQ(result->centers.rows(), 3) << "k=" << k;
    EXPECT_EQ(result->inertia, 0.0);
    for (int64_t s : result->sizes) EXPECT_EQ(s, 3);
  }
}

TEST_F(KMeansTest, EveryReturnedClusterIsNonEmpty) {
  // Many duplicates plus a few far points: seeding and Lloyd steps leave clusters starving,
  // which must be re-seeded or dropped, never returned empty.
  RowMatrixXd points(106, 2);
  points.setZero();
  for (int i = 100; i < 106; ++i) points.row(i) << 100.0 + i, -50.0 * (i % 2);
  for (uint64_t seed = 0; seed < 10; ++seed) {
    KMeansOptions options;
    options.clusters = 8;
    options.seed = seed;
    auto result = KMeans(points, options);
    ASSERT_TRUE(result.ok());
    EXPECT_LE(result->centers.rows(), 7);  // 7 distinct points
    int64_t total = 0;
    for (int64_t s : result->sizes) {
      EXPECT_GE(s, 1);
      total += s;
    }
    EXPECT_EQ(total, points.rows());
    for (int a : result->assignment) {
      EXPECT_GE(a, 0);
      EXPECT_LT(a, result->centers.rows());
    }
  }
}

TEST_F(KMeansTest, IterationsAreBounded) {
  const RowMatrixXd points = Blobs(FourCorners(), 100, 3.0, 5);
  KMeansOptions options;
  options.clusters = 16;
  options.max_iterations = 2;
  auto result = KMeans(points, options);
  ASSERT_TRUE(result.ok());
  EXPECT_LE(result->iterations, 2);
}

TEST_F(KMeansTest, RefusesBadInput) {
  KMeansOptions options;
  EXPECT_EQ(KMeans(RowMatrixXd(0, 3), options).status().code(), absl::StatusCode::kInvalidArgument);
  RowMatrixXd points = RowMatrixXd::Zero(4, 2);
  options.clusters = 0;
  auto bad_k = KMeans(points, options);
  EXPECT_EQ(bad_k.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_k.status().message().find("clusters"), std::string::npos);
  options.clusters = 2;
  options.max_iterations = 0;
  EXPECT_NE(KMeans(points, options).status().message().find("max_iterations"), std::string::npos);
  options.max_iterations = 10;
  points(1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(KMeans(points, options).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(KMeansTest, AssignToNearestGivesExactSquaredDistances) {
  RowMatrixXd centers(2, 2);
  centers << 0, 0, 10, 10;
  RowMatrixXd points(3, 2);
  points << 1, 2, 9, 9, 10, 10;
  std::vector<int> assignment;
  std::vector<double> d2;
  AssignToNearest(points, centers, &assignment, &d2);
  EXPECT_EQ(assignment, (std::vector<int>{0, 1, 1}));
  EXPECT_EQ(d2, (std::vector<double>{5.0, 2.0, 0.0}));
}

}  // namespace
}  // namespace rtdiff
