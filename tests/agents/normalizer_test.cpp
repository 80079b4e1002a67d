#include "kerb/agents/normalizer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "kerb/sim/rng.hpp"

namespace kerb::agents {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// 3 x 1000 samples with very different means and spreads per entry.
MatrixXd samples() {
  sim::Rng rng(41);
  MatrixXd x(3, 1000);
  for (Eigen::Index i = 0; i < x.cols(); ++i) {
    x(0, i) = 5.0 + 0.1 * rng.normal();
    x(1, i) = -300.0 + 20.0 * rng.normal();
    x(2, i) = rng.uniform(-1.0, 1.0);
  }
  return x;
}

TEST(RunningNormalizer, MergedPerLearnerStatisticsEqualOnePassStatistics) {
  const MatrixXd x = samples();
  // Reference: the two-pass mean and population variance.
  const VectorXd mean = x.rowwise().mean();
  const VectorXd var = (x.colwise() - mean).array().square().rowwise().mean();

  RunningNormalizer whole(3);
  whole.update(x);
  // Three "learners" of unequal size, one fed sample by sample, merged in a fixed order.
  RunningNormalizer a(3), b(3), c(3), merged(3);
  for (Eigen::Index i = 0; i < 100; ++i) a.update(x.col(i));
  b.update(x.middleCols(100, 450));
  c.update(x.middleCols(550, 450));
  merged.merge(a);
  merged.merge(b);
  merged.merge(c);

  EXPECT_EQ(whole.count(), 1000u);
  EXPECT_EQ(merged.count(), 1000u);
  for (Eigen::Index k = 0; k < 3; ++k) {
    EXPECT_NEAR(whole.mean()(k), mean(k), 1e-12 * std::abs(mean(k)) + 1e-15) << k;
    EXPECT_NEAR(merged.mean()(k), mean(k), 1e-12 * std::abs(mean(k)) + 1e-15) << k;
    EXPECT_NEAR(whole.variance()(k), var(k), 1e-10 * var(k)) << k;
    EXPECT_NEAR(merged.variance()(k), var(k), 1e-10 * var(k)) << k;
  }
}

TEST(RunningNormalizer, NormalizeStandardizesAndClips) {
  const MatrixXd x = samples();
  RunningNormalizer n(3, NormalizerConfig{.clip = 2.0, .epsilon = 1e-8});
  n.update(x);
  const MatrixXd z = n.normalize(x);
  EXPECT_LE(z.cwiseAbs().maxCoeff(), 2.0);
  // The uniform entry (|z| <= sqrt(3) < 2) is not clipped: mean 0, variance 1.
  EXPECT_NEAR(z.row(2).mean(), 0.0, 1e-12);
  EXPECT_NEAR(z.row(2).squaredNorm() / 1000.0, 1.0, 1e-6);
  MatrixXd far(3, 1);
  far << 1e6, -1e6, 0.0;
  const MatrixXd clipped = n.normalize(far);
  EXPECT_EQ(clipped(0, 0), 2.0);
  EXPECT_EQ(clipped(1, 0), -2.0);
  // In place: out may be x.
  MatrixXd y = x;
  n.normalize(y, y);
  EXPECT_EQ(y, z);
}

TEST(RunningNormalizer, EmptyStatisticsLeaveVectorsAlmostUnchanged) {
  const RunningNormalizer n(2);
  MatrixXd x(2, 1);
  x << 0.3, -4.0;
  EXPECT_NEAR(n.normalize(x)(0, 0), 0.3, 1e-8);
  EXPECT_NEAR(n.normalize(x)(1, 0), -4.0, 1e-7);
}

TEST(RunningNormalizer, FrozenStatisticsIgnoreUpdatesAndMerges) {
  const MatrixXd x = samples();
  RunningNormalizer n(3), other(3);
  n.update(x.leftCols(10));
  other.update(x.rightCols(10));
  const VectorXd mean = n.mean();
  n.set_frozen(true);
  n.update(x);
  n.merge(other);
  EXPECT_EQ(n.count(), 10u);
  EXPECT_EQ(n.mean(), mean);
  n.set_frozen(false);
  n.merge(other);
  EXPECT_EQ(n.count(), 20u);
}

TEST(RunningNormalizer, RejectsWrongSizesAndNonFiniteSamples) {
  RunningNormalizer n(2);
  EXPECT_THROW(n.update(MatrixXd::Zero(3, 4)), std::invalid_argument);
  EXPECT_THROW(n.merge(RunningNormalizer(3)), std::invalid_argument);
  MatrixXd bad = MatrixXd::Zero(2, 2);
  bad(1, 1) = std::nan("");
  EXPECT_THROW(n.update(bad), std::invalid_argument);
  EXPECT_EQ(n.count(), 0u);
  EXPECT_THROW(RunningNormalizer(2, NormalizerConfig{.clip = 0.0}), std::invalid_argument);
}

}  // namespace
}  // namespace kerb::agents
