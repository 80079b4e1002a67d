#include "kerb/algorithms/algorithm.hpp"

#include <gtest/gtest.h>

#include "sample_batches.hpp"

namespace kerb::algorithms {
namespace {

using test_support::SampleBatches;

// The pool's J_risk weighs each learner's J_risk by the steps it averages over: all of a set's steps by
// default, fewer when some came from replayed starts (LearnerBatch::risk_samples).
TEST(PooledSamples, JRiskWeighsEachLearnerByTheStepsItsEstimateAverages) {
  SampleBatches data({1.0, 4.0, 10.0}, 16, -1.0, 0.1);
  PooledSamples pool;
  pool.gather(data.batches);
  EXPECT_DOUBLE_EQ(pool.risk_estimates(0), 5.0);  // 16 steps each
  EXPECT_EQ(pool.states.cols(), 48);
  data.batches[1].risk_samples = 4;  // learner 1's estimate is of 4 steps, learner 2's of 12
  data.batches[2].risk_samples = 12;
  pool.gather(data.batches);
  EXPECT_DOUBLE_EQ(pool.risk_estimates(0), (16 * 1.0 + 4 * 4.0 + 12 * 10.0) / 32.0);
  EXPECT_EQ(pool.states.cols(), 48);  // every sample is still pooled for the gradients
  const std::vector<char> feasible{1, 1, 0};
  pool.gather(data.batches, &feasible);
  EXPECT_DOUBLE_EQ(pool.risk_estimates(0), (16 * 1.0 + 4 * 4.0) / 20.0);
  EXPECT_EQ(pool.states.cols(), 32);
}

}  // namespace
}  // namespace kerb::algorithms
