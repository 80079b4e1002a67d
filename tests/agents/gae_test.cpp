#include "kerb/agents/gae.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace kerb::agents {
namespace {

TEST(Gae, HandComputedCaseWithTerminationTruncationAndRestart) {
  // gamma 0.9, lambda 0.8; steps: continues, terminated, continues, truncated (final value 3).
  const std::vector<double> rewards{1, 2, 3, 4}, values{0.5, 1.0, 1.5, 2.0}, finals{0, 0, 0, 3.0};
  const std::vector<StepEnd> ends{StepEnd::kContinues, StepEnd::kTerminated, StepEnd::kContinues,
                                  StepEnd::kTruncated};
  std::vector<double> adv(4), targets(4);
  compute_gae(rewards, values, ends, finals, /*bootstrap_value=*/10.0, 0.9, 0.8, adv, targets);
  // t=3: 4 + 0.9*3 - 2 = 4.7; t=2: 3 + 0.9*2 - 1.5 + 0.72*4.7 = 6.684; t=1: 2 - 1 = 1;
  // t=0: 1 + 0.9*1 - 0.5 + 0.72*1 = 2.12. The bootstrap 10 is never used (the last step truncated).
  EXPECT_NEAR(adv[3], 4.7, 1e-12);
  EXPECT_NEAR(adv[2], 6.684, 1e-12);
  EXPECT_NEAR(adv[1], 1.0, 1e-12);
  EXPECT_NEAR(adv[0], 2.12, 1e-12);
  EXPECT_NEAR(targets[0], 2.62, 1e-12);
  EXPECT_NEAR(targets[1], 2.0, 1e-12);
  EXPECT_NEAR(targets[2], 8.184, 1e-12);
  EXPECT_NEAR(targets[3], 6.7, 1e-12);
}

TEST(Gae, LambdaOneWithTheCutBootstrapIsTheNStepReturn) {
  // The paper's n-step return with gamma^n on the bootstrap (docs/paper.md, erratum 3):
  // R_0 = 1 + 0.5 * 1 + 0.25 * 5 = 2.75.
  const std::vector<double> rewards{1, 1}, values{0, 0}, finals{0, 0};
  const std::vector<StepEnd> ends{StepEnd::kContinues, StepEnd::kContinues};
  std::vector<double> adv(2), targets(2);
  compute_gae(rewards, values, ends, finals, 5.0, 0.5, 1.0, adv, targets);
  EXPECT_NEAR(targets[0], 2.75, 1e-12);
  EXPECT_NEAR(targets[1], 3.5, 1e-12);
}

TEST(Gae, LambdaZeroIsTheOneStepTdError) {
  const std::vector<double> rewards{1, 2, 3}, values{4, 5, 6}, finals{0, 0, 0};
  const std::vector<StepEnd> ends(3, StepEnd::kContinues);
  std::vector<double> adv(3), targets(3);
  compute_gae(rewards, values, ends, finals, 7.0, 0.9, 0.0, adv, targets);
  EXPECT_NEAR(adv[0], 1 + 0.9 * 5 - 4, 1e-12);
  EXPECT_NEAR(adv[1], 2 + 0.9 * 6 - 5, 1e-12);
  EXPECT_NEAR(adv[2], 3 + 0.9 * 7 - 6, 1e-12);
}

TEST(Gae, RejectsMismatchedLengths) {
  const std::vector<double> three(3), two(2);
  const std::vector<StepEnd> ends(3);
  std::vector<double> adv(3), targets(3);
  EXPECT_THROW(compute_gae(three, two, ends, three, 0, 0.9, 0.9, adv, targets), std::invalid_argument);
}

}  // namespace
}  // namespace kerb::agents
