// One PPO update as the PyTorch reference measures it: the clipped policy update plus the
// value critic's fit, 10 epochs of minibatches of 64, 2 x 100 ELU networks, at batch 64 and 1024
// (lane-keeping sizes: 2 observations, 1 action).
#include <benchmark/benchmark.h>

#include "kerb/agents/critic.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/ppo.hpp"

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
