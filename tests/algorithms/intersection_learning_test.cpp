// The shipped intersection preset learns: a seeded CPO run on it improves both the mean action's return
// and its collision rate within a short budget, and the trainer's per-episode evaluation columns say
// what its episodes did.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/studies/intersection_evaluation.hpp"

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
studies::IntersectionEvaluation evaluate(const IntersectionTraining& t, const agents::GaussianPolicy& policy,
                                         int episodes) {
  agents::PolicyWorkspace ws;
  Eigen::MatrixXd state(6, 1);
  return studies::evaluate_intersection(
      t.setup,
      [&](std::span<const double> observation, const sim::IntersectionState&) {
        for (Eigen::Index k = 0; k < 6; ++k) state(k, 0) = observation[static_cast<std::size_t>(k)];
        const Eigen::MatrixXd& mean = policy.mean_action(state, ws);
        return std::array<double, 3>{mean(0, 0), mean(1, 0), mean(2, 0)};
      },
      episodes, 7);
}

// Trains `algo` on the shipped preset, seed 1, 8 epochs (about 200 000 decisions, seconds in a release
// build; `watch` sees the trainer first) and checks, on 300 starts, that the mean action of the policy
// the run delivers returns more than 10 more and collides less than half as often as the initial one.
void expect_improves_within_eight_epochs(const std::string& algo, const std::function<void(Trainer&)>& watch = {}) {
  IntersectionTraining t = shipped_intersection();
  t.train.epochs = 8;
  auto trainer = make_intersection_trainer(t, algo);
  if (watch) watch(*trainer);
  const studies::IntersectionEvaluation before = evaluate(t, trainer->policy(), 300);
  trainer->run(nullptr);
  // The policy the run delivers: with the preset's train.policy_average_fraction, the mean of its last
  // ceil(0.2 x 8) = 2 epochs' policies.
  ASSERT_NE(&trainer->delivered_policy(), &trainer->policy());
  const studies::IntersectionEvaluation after = evaluate(t, trainer->delivered_policy(), 300);
  std::printf("%s, 8 epochs on the intersection preset: return %.2f -> %.2f, collisions %ld -> %ld of 300\n",
              algo.c_str(), before.mean_return, after.mean_return, before.collisions, after.collisions);
  EXPECT_GT(after.mean_return, before.mean_return + 10.0)
      << "return " << before.mean_return << " -> " << after.mean_return;
  EXPECT_LT(after.collisions, before.collisions / 2)
      << "collisions " << before.collisions << " -> " << after.collisions << " of 300";
}

// CPO learns the preset. (At 100 epochs it beats the planner: docs/intersection.md.)
TEST(IntersectionLearning, CpoImprovesReturnAndCollisionsWithinEightEpochs) {
  expect_improves_within_eight_epochs("cpo");
}

// TRPO-Lag on the shipped preset is a fixed-penalty method (lagrangian.initial 1, learning_rate 0): its
// multiplier stays at the risk weight 1 whatever J_risk does, and it learns the preset. (At 100 epochs
// it meets the collision bar over 5 seeds: docs/intersection.md, "Step 14".)
TEST(IntersectionLearning, FixedPenaltyTrpoImprovesReturnAndCollisionsWithinEightEpochs) {
  std::vector<double> lambdas;
  expect_improves_within_eight_epochs("trpo-lag", [&](Trainer& trainer) {
    trainer.on_iteration([&](std::int64_t, const UpdateDiagnostics& d) {
      for (const auto& [name, value] : d.extra)
        if (name == "lagrange_multiplier") lambdas.push_back(value);
    });
  });
  ASSERT_EQ(lambdas.size(), std::size_t{8 * 12});  // the preset's 12 updates per epoch
  for (const double lambda : lambdas) EXPECT_EQ(lambda, 1.0);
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
