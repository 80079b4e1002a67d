#include "kerb/algorithms/ppo.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace kerb::algorithms {
namespace {

agents::GaussianPolicy small_policy(std::uint64_t seed) {
  agents::PolicyConfig config;
  config.hidden = {8, 8};
  config.output_scale = 0.5;  // a policy whose outputs depend visibly on its inputs
  agents::GaussianPolicy policy(2, {-1.0}, {1.0}, config);
  sim::Rng rng(seed);
  policy.init(rng);
  return policy;
}

TEST(Ppo, ClippedSurrogateGradientMatchesFiniteDifferences) {
  agents::GaussianPolicy policy = small_policy(1);
  sim::Rng rng(2);
  const Eigen::Index n = 40;
  Eigen::MatrixXd states(2, n), actions(1, n);
  for (Eigen::Index i = 0; i < n; ++i) states.col(i) << rng.normal(), rng.normal();
  agents::PolicyWorkspace ws;
  actions = policy.sample(states, rng, ws);
  const Eigen::VectorXd old_log_probs = policy.log_prob(states, actions, ws);
  Eigen::VectorXd advantages(n);
  for (Eigen::Index i = 0; i < n; ++i) advantages(i) = rng.normal();
  // Move away from the old policy so that some ratios leave [0.8, 1.2] (the clip binds there).
  for (Eigen::Index k = 0; k < policy.param_count(); ++k) policy.params()(k) += 0.15 * rng.normal();

  Eigen::VectorXd weights, grad = Eigen::VectorXd::Zero(policy.param_count());
  double fraction = 0.0;
  clipped_surrogate(policy, states, actions, old_log_probs, advantages, 0.2, ws, weights, grad, fraction);
  EXPECT_GT(fraction, 0.05);  // the test covers clipped samples
  EXPECT_LT(fraction, 0.95);

  const double h = 1e-6;
  Eigen::VectorXd scratch = Eigen::VectorXd::Zero(policy.param_count());
  double worst = 0.0;
  for (Eigen::Index k = 0; k < policy.param_count(); k += 7) {
    const double keep = policy.params()(k);
    policy.params()(k) = keep + h;
    const double up = clipped_surrogate(policy, states, actions, old_log_probs, advantages, 0.2, ws, weights,
                                        scratch, fraction);
    policy.params()(k) = keep - h;
    const double down = clipped_surrogate(policy, states, actions, old_log_probs, advantages, 0.2, ws,
                                          weights, scratch, fraction);
    policy.params()(k) = keep;
    const double numeric = (up - down) / (2 * h);
    worst =
        std::max(worst, std::abs(numeric - grad(k)) / std::max(1e-6, std::abs(numeric) + std::abs(grad(k))));
  }
  EXPECT_LT(worst, 1e-5);
}

// A one-step problem: larger actions are better (advantage = action - mean). PPO must move the
// mean up, by a bounded amount, and the same rng seed must give the same update.
struct Bandit {
  agents::SampleSet set;
  LearnerBatch batch;
};

Bandit make_bandit(const agents::GaussianPolicy& policy, std::uint64_t seed) {
  Bandit b;
  sim::Rng rng(seed);
  const Eigen::Index n = 64;
  agents::PolicyWorkspace ws;
  b.set.observations = Eigen::MatrixXd::Zero(2, n);
  b.set.actions = policy.sample(b.set.observations, rng, ws);
  b.set.old_mean = ws.mean;
  b.set.old_std = ws.stddev;
  b.set.log_probs = policy.log_prob(b.set.observations, b.set.actions, ws);
  b.set.rewards = Eigen::VectorXd::Zero(n);
  b.batch.samples = &b.set;
  b.batch.advantages = (b.set.actions.row(0).array() - b.set.old_mean(0, 0)).matrix().transpose();
  b.batch.risk_advantages = {Eigen::VectorXd::Zero(n)};
  b.batch.risk_estimates = Eigen::VectorXd::Zero(1);
  return b;
}

TEST(Ppo, MovesTheMeanTowardsHigherAdvantageWithinTheTrustOfTheClip) {
  agents::GaussianPolicy policy = small_policy(3);
  const Bandit bandit = make_bandit(policy, 4);
  const double before = policy.mean_action(Eigen::VectorXd::Zero(2))(0);
  PpoConfig config;
  config.learning_rate = 3e-3;
  Ppo ppo(policy.param_count(), config);
  sim::Rng rng(5);
  const UpdateDiagnostics d = ppo.update({&bandit.batch, 1}, policy, rng);
  const double after = policy.mean_action(Eigen::VectorXd::Zero(2))(0);
  EXPECT_GT(after, before + 0.01);
  EXPECT_GT(d.surrogate_after, d.surrogate_before);
  EXPECT_GT(d.kl, 0.0);
  EXPECT_EQ(d.gradient_steps, 10);  // 10 epochs of one 64-sample minibatch
}

TEST(Ppo, SameSeedSameUpdate) {
  auto run = [](std::uint64_t seed) {
    agents::GaussianPolicy policy = small_policy(3);
    const Bandit bandit = make_bandit(policy, 4);
    PpoConfig config;
    config.minibatch = 16;  // shuffles matter
    Ppo ppo(policy.param_count(), config);
    sim::Rng rng(seed);
    ppo.update({&bandit.batch, 1}, policy, rng);
    return policy.params();
  };
  EXPECT_EQ(run(9), run(9));
  EXPECT_NE(run(9), run(10));
}

// The update's diagnostics are those of the final policy, taken from one forward pass (the last KL
// check's when target_kl is on): the same numbers, to the bit, as computing them afresh; with and without
// target_kl and with an update that stops early.
TEST(Ppo, DiagnosticsAreTheFinalPolicysToTheBit) {
  for (const double target_kl : {0.0, 1e-4, 1e3}) {
    SCOPED_TRACE(target_kl);
    agents::GaussianPolicy policy = small_policy(3);
    Bandit bandit = make_bandit(policy, 4);
    sim::Rng draw(6);
    for (double& x : bandit.set.observations.reshaped()) x = 0.1 * draw.normal();
    agents::PolicyWorkspace ws;
    bandit.set.log_probs = policy.log_prob(bandit.set.observations, bandit.set.actions, ws);
    bandit.set.old_mean = ws.mean;
    bandit.set.old_std = ws.stddev;
    PpoConfig config;
    config.learning_rate = 3e-4;
    config.target_kl = target_kl;
    Ppo ppo(policy.param_count(), config);
    sim::Rng rng(5);
    const UpdateDiagnostics d = ppo.update({&bandit.batch, 1}, policy, rng);
    if (target_kl == 1e-4) {
      EXPECT_LT(d.gradient_steps, 10);  // stopped early
    }
    if (target_kl == 1e3) {
      EXPECT_EQ(d.gradient_steps, 10);
    }
    agents::PolicyWorkspace fresh;
    EXPECT_EQ(d.kl, policy.mean_kl(bandit.set.observations, bandit.set.old_mean, bandit.set.old_std, fresh));
    EXPECT_EQ(d.entropy, policy.entropy(bandit.set.observations, fresh).mean());
  }
  // The surrogate's value without its gradient is clipped_surrogate()'s, to the bit.
  agents::GaussianPolicy policy = small_policy(3);
  const Bandit bandit = make_bandit(policy, 7);
  agents::GaussianPolicy moved = policy;
  moved.params().array() += 0.05;
  agents::PolicyWorkspace ws;
  Eigen::VectorXd weights, grad = Eigen::VectorXd::Zero(policy.param_count());
  double fraction = 0.0;
  const double with_gradient = clipped_surrogate(moved, bandit.set.observations, bandit.set.actions,
                                                 bandit.set.log_probs, bandit.batch.advantages, 0.2, ws, weights,
                                                 grad, fraction);
  EXPECT_GT(fraction, 0.0);  // some terms clipped
  EXPECT_EQ(clipped_surrogate_value(moved.log_prob(bandit.set.observations, bandit.set.actions, ws),
                                    bandit.set.log_probs, bandit.batch.advantages, 0.2),
            with_gradient);
}

TEST(Ppo, RejectsBadSettings) {
  PpoConfig config;
  config.clip = 0.0;
  EXPECT_THROW(Ppo(10, config), std::invalid_argument);
  config = PpoConfig{};
  config.epochs = 0;
  EXPECT_THROW(Ppo(10, config), std::invalid_argument);
}

}  // namespace
}  // namespace kerb::algorithms
