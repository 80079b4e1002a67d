#include "kerb/agents/critic.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "support/alloc_counter.hpp"

namespace kerb::agents {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

struct Data {
  MatrixXd states;
  VectorXd targets;
};

// 300 states in [-1, 1]^2 with the smooth target sin(2 s0) + s1^2.
Data smooth_data() {
  sim::Rng rng(51);
  Data d{MatrixXd(2, 300), VectorXd(300)};
  for (Eigen::Index i = 0; i < 300; ++i) {
    d.states(0, i) = rng.uniform(-1.0, 1.0);
    d.states(1, i) = rng.uniform(-1.0, 1.0);
    d.targets(i) = std::sin(2.0 * d.states(0, i)) + d.states(1, i) * d.states(1, i);
  }
  return d;
}

Critic small_critic(std::uint64_t seed) {
  Critic critic(2, CriticConfig{.hidden = {32, 32}, .output_scale = 1.0});
  sim::Rng rng(seed);
  critic.init(rng);
  return critic;
}

TEST(Critic, FitCutsTheRegressionLossOnASmoothTargetTwentyfold) {
  const Data d = smooth_data();
  Critic critic = small_critic(1);
  MlpWorkspace ws;
  const double before = critic.loss(d.states, d.targets, ws);
  Adam adam(critic.param_count(), AdamConfig{.learning_rate = 3e-3});
  sim::Rng shuffle(2);
  const double after = critic.fit(d.states, d.targets, adam, 150, 64, shuffle);  // 300 = 4 x 64 + 44
  EXPECT_LT(after, before / 20.0) << "before " << before << ", after " << after;
  EXPECT_EQ(adam.step_count(), 150 * 5);
  EXPECT_DOUBLE_EQ(after, critic.loss(d.states, d.targets, ws));  // the returned loss is the final one
}

TEST(Critic, FitIsDeterministicForASeedAndDependsOnTheShuffle) {
  const Data d = smooth_data();
  Critic a = small_critic(3), b = small_critic(3), c = small_critic(3);
  Adam adam_a(a.param_count()), adam_b(b.param_count()), adam_c(c.param_count());
  sim::Rng rng_a(4), rng_b(4), rng_c(5);
  a.fit(d.states, d.targets, adam_a, 3, 32, rng_a);
  b.fit(d.states, d.targets, adam_b, 3, 32, rng_b);
  c.fit(d.states, d.targets, adam_c, 3, 32, rng_c);
  EXPECT_EQ(a.params(), b.params());
  EXPECT_NE(a.params(), c.params());
}

TEST(Critic, PredictGivesOneValuePerState) {
  const Data d = smooth_data();
  const Critic critic = small_critic(6);
  MlpWorkspace ws;
  const VectorXd values = critic.predict(d.states);
  ASSERT_EQ(values.size(), 300);
  EXPECT_EQ(values.transpose(), critic.net().forward(d.states, ws));
}

TEST(Critic, RepeatedFitsOfOneBatchSizeDoNotAllocate) {
  if (!kerb::test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off (sanitizer build)";
  const Data d = smooth_data();
  Critic critic = small_critic(7);
  Adam adam(critic.param_count());
  sim::Rng rng(8);
  critic.fit(d.states, d.targets, adam, 1, 64, rng);
  kerb::test::AllocationGuard guard;
  critic.fit(d.states, d.targets, adam, 2, 64, rng);
  EXPECT_EQ(guard.count(), 0u);
}

TEST(Critic, FitRejectsMismatchedInputs) {
  const Data d = smooth_data();
  Critic critic = small_critic(9);
  Adam adam(critic.param_count()), wrong(3);
  sim::Rng rng(10);
  EXPECT_THROW(critic.fit(d.states, d.targets.head(10), adam, 1, 64, rng), std::invalid_argument);
  EXPECT_THROW(critic.fit(d.states, d.targets, wrong, 1, 64, rng), std::invalid_argument);
  EXPECT_THROW(critic.fit(d.states, d.targets, adam, 1, 0, rng), std::invalid_argument);
}

}  // namespace
}  // namespace kerb::agents
