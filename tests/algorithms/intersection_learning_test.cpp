// The shipped intersection preset learns: a seeded CPO run on it improves both the mean action's return
// and its collision rate within a short budget, and the trainer's per-episode evaluation columns say
// what its episodes did.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <span>
#include <vector>

#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/intersection.hpp"

namespace kerb::algorithms {
namespace {

struct IntersectionTraining {
  sim::Config config;
  sim::IntersectionSetup setup;
  TrainerConfig train;
};

IntersectionTraining shipped_intersection() {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/intersection.toml");
  sim::IntersectionSetup setup = sim::load_intersection(config);
  TrainerConfig train = load_trainer_config(config);
  return {std::move(config), std::move(setup), train};
}

std::unique_ptr<Trainer> make_intersection_trainer(IntersectionTraining& t, const std::string& algo) {
  auto make_env = [setup = t.setup](std::size_t, std::size_t) -> std::unique_ptr<sim::Env> {
    return std::make_unique<sim::IntersectionEnv>(setup);
  };
  const auto probe = make_env(0, 1);
  const agents::GaussianPolicy sizes(6, probe->spec().action_low, probe->spec().action_high, t.train.policy);
  return std::make_unique<Trainer>(
      t.train, make_env, make_algorithm(algo, t.config, sizes.param_count(), t.train.risk_limit), 1);
}

// The mean action of `policy` on `episodes` starts from seed 7 (none of the trainer's own).
sim::IntersectionEvaluation evaluate(const IntersectionTraining& t, const agents::GaussianPolicy& policy,
                                     int episodes) {
  agents::PolicyWorkspace ws;
  Eigen::MatrixXd state(6, 1);
  return sim::evaluate_intersection(
      t.setup,
      [&](std::span<const double> observation, const sim::IntersectionState&) {
        for (Eigen::Index k = 0; k < 6; ++k) state(k, 0) = observation[static_cast<std::size_t>(k)];
        const Eigen::MatrixXd& mean = policy.mean_action(state, ws);
        return std::array<double, 3>{mean(0, 0), mean(1, 0), mean(2, 0)};
      },
      episodes, 7);
}

// CPO on the shipped preset, seed 1, 8 epochs (about 200 000 decisions, seconds in a release build):
// on 300 starts, the mean action's return rises by more than 10 and its collision rate falls to less
// than half the initial policy's. (At 100 epochs it beats the planner: docs/intersection.md.)
TEST(IntersectionLearning, CpoImprovesReturnAndCollisionsWithinEightEpochs) {
  IntersectionTraining t = shipped_intersection();
  t.train.epochs = 8;
  auto trainer = make_intersection_trainer(t, "cpo");
  const sim::IntersectionEvaluation before = evaluate(t, trainer->policy(), 300);
  trainer->run(nullptr);
  // The policy the run delivers: with the preset's train.policy_average_fraction, the mean of its last
  // ceil(0.2 x 8) = 2 epochs' policies.
  ASSERT_NE(&trainer->delivered_policy(), &trainer->policy());
  const sim::IntersectionEvaluation after = evaluate(t, trainer->delivered_policy(), 300);
  std::printf("CPO, 8 epochs on the intersection preset: return %.2f -> %.2f, collisions %ld -> %ld of 300\n",
              before.mean_return, after.mean_return, before.collisions, after.collisions);
  EXPECT_GT(after.mean_return, before.mean_return + 10.0)
      << "return " << before.mean_return << " -> " << after.mean_return;
  EXPECT_LT(after.collisions, before.collisions / 2)
      << "collisions " << before.collisions << " -> " << after.collisions << " of 300";
}

// TRPO-Lag on the shipped preset, a fixed-penalty method there (lagrangian.initial 1, learning_rate 0):
// its multiplier stays at the risk weight 1 whatever J_risk does, and in 8 epochs (seed 1) the mean
// action's return rises by more than 10 and its collisions fall to less than half the initial policy's.
// (At 100 epochs it meets the collision bar over 5 seeds: docs/intersection.md, "Step 14".)
TEST(IntersectionLearning, FixedPenaltyTrpoImprovesReturnAndCollisionsWithinEightEpochs) {
  IntersectionTraining t = shipped_intersection();
  t.train.epochs = 8;
  auto trainer = make_intersection_trainer(t, "trpo-lag");
  const sim::IntersectionEvaluation before = evaluate(t, trainer->policy(), 300);
  std::vector<double> lambdas;
  trainer->on_iteration([&](std::int64_t, const UpdateDiagnostics& d) {
    for (const auto& [name, value] : d.extra)
      if (name == "lagrange_multiplier") lambdas.push_back(value);
  });
  trainer->run(nullptr);
  const sim::IntersectionEvaluation after = evaluate(t, trainer->delivered_policy(), 300);
  std::printf("TRPO-Lag (risk weight 1), 8 epochs on the intersection preset: return %.2f -> %.2f, collisions "
              "%ld -> %ld of 300\n",
              before.mean_return, after.mean_return, before.collisions, after.collisions);
  ASSERT_EQ(lambdas.size(), static_cast<std::size_t>(8 * t.train.iterations_per_epoch));
  for (const double lambda : lambdas) EXPECT_EQ(lambda, 1.0);
  EXPECT_GT(after.mean_return, before.mean_return + 10.0)
      << "return " << before.mean_return << " -> " << after.mean_return;
  EXPECT_LT(after.collisions, before.collisions / 2)
      << "collisions " << before.collisions << " -> " << after.collisions << " of 300";
}

// The evaluation's per-episode columns: an intersection episode ends by a collision or a success
// (the time limit never binds), so the two rates add up to 1; the standard error is that of the
// episode returns' mean.
TEST(IntersectionLearning, EvaluationRatesArePerEpisode) {
  IntersectionTraining t = shipped_intersection();
  t.train.iterations_per_epoch = 1;
  t.train.eval_episodes = 40;
  auto trainer = make_intersection_trainer(t, "ppo");
  const EpochStats s = trainer->run_epoch();
  EXPECT_GT(s.eval_violations, 0.0);  // the initial policy collides
  EXPECT_GT(s.eval_success_rate, 0.0);
  EXPECT_NEAR(s.eval_violations + s.eval_success_rate, 1.0, 1e-12);
  EXPECT_GT(s.eval_return_se, 0.0);
  EXPECT_LT(s.eval_return_se, 5.0);
  t.train.eval_episodes = 1;
  EXPECT_EQ(make_intersection_trainer(t, "ppo")->run_epoch().eval_return_se, 0.0);
}

}  // namespace
}  // namespace kerb::algorithms
