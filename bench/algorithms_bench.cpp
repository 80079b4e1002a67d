// PPO's cost: one update as the PyTorch reference measures it: the clipped policy update plus the
// value critic's fit, 10 epochs of minibatches of 64, 2 x 100 ELU networks, at batch 64 and 1024
// (lane-keeping sizes: 2 observations, 1 action).
#include <benchmark/benchmark.h>

#include <memory>

#include "kerb/agents/critic.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace {

void BM_PpoUpdateWithValueFit(benchmark::State& state) {
  using namespace kerb;
  const Eigen::Index batch = state.range(0);
  agents::GaussianPolicy policy(2, {-0.785}, {0.785});
  agents::Critic value(2);
  sim::Rng rng(1);
  policy.init(rng);
  value.init(rng);
  agents::SampleSet set;
  set.observations = Eigen::MatrixXd::Random(2, batch);
  agents::PolicyWorkspace ws;
  set.actions = policy.sample(set.observations, rng, ws);
  set.old_mean = ws.mean;
  set.old_std = ws.stddev;
  set.log_probs = policy.log_prob(set.observations, set.actions, ws);
  set.rewards = Eigen::VectorXd::Random(batch);
  algorithms::LearnerBatch b;
  b.samples = &set;
  b.advantages = Eigen::VectorXd::Random(batch);
  b.risk_advantages = Eigen::VectorXd::Zero(batch);
  const Eigen::VectorXd targets = Eigen::VectorXd::Random(batch);
  const agents::GaussianPolicy start = policy;
  algorithms::Ppo ppo(policy.param_count(), algorithms::PpoConfig{});
  agents::Adam adam(value.param_count());
  for (auto _ : state) {
    policy.params() = start.params();  // every update starts from the same policy
    benchmark::DoNotOptimize(ppo.update({&b, 1}, policy, rng).kl);
    benchmark::DoNotOptimize(value.fit(set.observations, targets, adam, 10, 64, rng));
  }
}
BENCHMARK(BM_PpoUpdateWithValueFit)->Arg(64)->Arg(1024)->Unit(benchmark::kMillisecond);

}  // namespace

namespace {

// One full iteration of training at the paper's settings: 4 learners x 16 lane-keeping steps with the
// shared policy, GAE for reward and risk, both critics fitted (10 passes), one PPO update.
void BM_PpoIteration(benchmark::State& state) {
  using namespace kerb;
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  const sim::LaneKeepingSetup lane = sim::load_lane_keeping(config);
  algorithms::TrainerConfig train = algorithms::load_trainer_config(config);
  const algorithms::PpoConfig ppo = algorithms::load_ppo_config(config);
  train.iterations_per_epoch = 1;  // run_epoch() = one iteration
  train.eval_episodes = 0;
  auto make_env = [&lane](std::size_t i, std::size_t n) -> std::unique_ptr<sim::Env> {
    sim::LaneKeepingConfig c = lane.env;
    if (i < n) {
      c.start_stretch_count = static_cast<int>(n);
      c.start_stretch_index = static_cast<int>(i);
    }
    return std::make_unique<sim::LaneKeepingEnv>(lane.road, lane.vehicle, c);
  };
  const agents::GaussianPolicy sizes(2, {-0.785}, {0.785}, train.policy);
  algorithms::Trainer trainer(train, make_env, std::make_unique<algorithms::Ppo>(sizes.param_count(), ppo),
                              static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(trainer.run_epoch().kl);
  state.counters["env_steps_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()) *
                             static_cast<double>(train.learners * train.steps_per_iteration),
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PpoIteration)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
