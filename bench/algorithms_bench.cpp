// PPO's cost: one update as the PyTorch reference (bench/torch_reference.py) measures it: the clipped
// policy update plus the value critic's fit, 10 epochs of minibatches of 64, 2 x 100 ELU networks, at
// batch 64 and 1024 (lane-keeping sizes: 2 observations, 1 action).
#include <benchmark/benchmark.h>

#include <cstdint>
#include <memory>
#include <string>

#include "kerb/agents/critic.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace {

// Entries uniform in [-1, 1) from kerb's own generator: every benchmark gets the same data whatever
// ran before it (Eigen's Random() draws from the process-wide std::rand).
Eigen::MatrixXd uniform(Eigen::Index rows, Eigen::Index cols, kerb::sim::Rng& rng) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = 2.0 * rng.uniform() - 1.0;
  return m;
}

// Precision of the networks from a benchmark argument (0: double, 1: float).
kerb::agents::Precision precision_arg(std::int64_t arg) {
  return arg != 0 ? kerb::agents::Precision::kFloat : kerb::agents::Precision::kDouble;
}

// One learner's synthetic sample set of `batch` steps drawn from `policy`, with uniform rewards,
// advantages (and risk advantages when asked, else zero) and critic targets.
struct SyntheticSamples {
  kerb::agents::SampleSet set;
  kerb::algorithms::LearnerBatch batch;
  Eigen::VectorXd targets;

  SyntheticSamples(const kerb::agents::GaussianPolicy& policy, Eigen::Index n, kerb::sim::Rng& rng,
                   bool random_risk) {
    set.observations = uniform(2, n, rng);
    kerb::agents::PolicyWorkspace ws;
    set.actions = policy.sample(set.observations, rng, ws);
    set.old_mean = ws.mean;
    set.old_std = ws.stddev;
    set.log_probs = policy.log_prob(set.observations, set.actions, ws);
    set.rewards = uniform(n, 1, rng);
    batch.samples = &set;
    batch.advantages = uniform(n, 1, rng);
    batch.risk_advantages = {random_risk ? Eigen::VectorXd(uniform(n, 1, rng)) : Eigen::VectorXd::Zero(n)};
    batch.risk_estimates = Eigen::VectorXd::Zero(1);
    targets = uniform(n, 1, rng);
  }
  SyntheticSamples(const SyntheticSamples&) = delete;  // batch points into set
  SyntheticSamples& operator=(const SyntheticSamples&) = delete;
};

void BM_PpoUpdateWithValueFit(benchmark::State& state) {
  using namespace kerb;
  const Eigen::Index batch = state.range(0);
  agents::PolicyConfig pc;
  pc.precision = precision_arg(state.range(1));
  agents::CriticConfig cc;
  cc.precision = pc.precision;
  agents::GaussianPolicy policy(2, {-0.785}, {0.785}, pc);
  agents::Critic value(2, cc);
  sim::Rng rng(1);
  policy.init(rng);
  value.init(rng);
  const SyntheticSamples data(policy, batch, rng, false);
  const agents::SampleSet& set = data.set;
  const algorithms::LearnerBatch& b = data.batch;
  const Eigen::VectorXd& targets = data.targets;
  const agents::GaussianPolicy start = policy;
  algorithms::Ppo ppo(policy.param_count(), algorithms::PpoConfig{});
  agents::Adam adam(value.param_count());
  for (auto _ : state) {
    policy.params() = start.params();  // every update starts from the same policy
    benchmark::DoNotOptimize(ppo.update({&b, 1}, policy, rng).kl);
    benchmark::DoNotOptimize(value.fit(set.observations, targets, adam, 10, 64, rng));
  }
}
BENCHMARK(BM_PpoUpdateWithValueFit)
    ->ArgNames({"batch", "float"})
    ->ArgsProduct({{64, 1024}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

// CPO's update as the omnisafe-style PyTorch reference times it: the reward and risk gradients, two
// conjugate-gradient solves of 15 iterations (no early stop) on the Fisher-vector product, the dual
// step, the line search on the exact surrogates, then both critics fitted for 10 epochs of minibatches
// of 64. One learner's set of `batch` samples; its risk estimate just below the limit, so the dual runs. The
// Fisher products and the line search share out chunks of 256 samples over `threads` threads. auto:1
// solves with cpo.fisher_solve = "auto", the lane-keeping preset's: exactly through the Gram matrix where
// it has at most 256 rows (batch 64), by the same conjugate gradient above that.
void BM_CpoUpdateWithCritics(benchmark::State& state) {
  using namespace kerb;
  const Eigen::Index batch = state.range(0);
  agents::PolicyConfig pc;
  pc.precision = precision_arg(state.range(2));
  agents::CriticConfig cc;
  cc.precision = pc.precision;
  agents::GaussianPolicy policy(2, {-0.785}, {0.785}, pc);
  agents::Critic value(2, cc), risk(2, cc);
  sim::Rng rng(1);
  policy.init(rng);
  value.init(rng);
  risk.init(rng);
  SyntheticSamples data(policy, batch, rng, true);
  data.batch.risk_estimates = Eigen::VectorXd::Constant(1, 0.9);
  const agents::SampleSet& set = data.set;
  const algorithms::LearnerBatch& b = data.batch;
  const Eigen::VectorXd& targets = data.targets;
  const agents::GaussianPolicy start = policy;
  algorithms::CpoConfig config;
  config.cg_tolerance = 0.0;  // always 15 iterations, as the reference
  if (state.range(3) == 1) config.fisher_solve = algorithms::FisherSolve::kAuto;
  algorithms::Cpo cpo(config, 1.0);
  agents::ThreadPool pool(static_cast<int>(state.range(1)));
  cpo.set_thread_pool(&pool);
  agents::Adam value_adam(value.param_count()), risk_adam(risk.param_count());
  int line_search_trials = 0;
  for (auto _ : state) {
    policy.params() = start.params();  // every update starts from the same policy
    const algorithms::UpdateDiagnostics d = cpo.update({&b, 1}, policy, rng);
    for (const auto& [name, v] : d.extra)
      if (name == "line_search_trials") line_search_trials = static_cast<int>(v);
    benchmark::DoNotOptimize(value.fit(set.observations, targets, value_adam, 10, 64, rng));
    benchmark::DoNotOptimize(risk.fit(set.observations, targets, risk_adam, 10, 64, rng));
  }
  state.counters["line_search_trials"] = line_search_trials;
}
BENCHMARK(BM_CpoUpdateWithCritics)
    ->ArgNames({"batch", "threads", "float", "auto"})
    ->Args({64, 1, 0, 0})
    ->Args({64, 1, 1, 0})
    ->Args({64, 1, 1, 1})
    ->Args({1024, 1, 0, 0})
    ->Args({1024, 1, 1, 0})
    ->Args({1024, 2, 0, 0})
    ->Args({1024, 2, 1, 0})
    ->Args({16384, 1, 0, 0})
    ->Args({16384, 2, 0, 0})
    ->Args({16384, 2, 1, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

namespace {

// One full iteration of training at the paper's settings (4 learners x 16 lane-keeping steps) or
// larger: every learner steps its environment with the shared policy, GAE for reward and risk, both
// critics fitted (10 passes), one update of the algorithm. Args: learners, steps per learner, threads.
void BM_Iteration(benchmark::State& state, const char* algo) {
  using namespace kerb;
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  const sim::LaneKeepingSetup lane = sim::load_lane_keeping(config);
  algorithms::TrainerConfig train = algorithms::load_trainer_config(config);
  train.learners = static_cast<int>(state.range(0));
  train.steps_per_iteration = state.range(1);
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
  algorithms::Trainer trainer(train, make_env,
                              algorithms::make_algorithm(algo, config, sizes.param_count(), train.risk_limit),
                              static_cast<int>(state.range(2)));
  for (auto _ : state) benchmark::DoNotOptimize(trainer.run_epoch().kl);
  state.counters["env_steps_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()) *
                             static_cast<double>(train.learners * train.steps_per_iteration),
                         benchmark::Counter::kIsRate);
}
// Every algorithm at the paper's size (1 and 2 threads) and at 16 learners x 256 steps.
const bool kIterationsRegistered = [] {
  for (const char* algo : {"ppo", "cpo", "pcpo"}) {
    benchmark::RegisterBenchmark((std::string("BM_Iteration/") + algo).c_str(), BM_Iteration, algo)
        ->ArgNames({"learners", "steps", "threads"})
        ->Args({4, 16, 1})
        ->Args({4, 16, 2})
        ->Args({16, 256, 2})
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  // Scaling from 1 to 16 learners of 16 steps (the paper's 4 in the middle), on 1 and 2 threads:
  // env_steps_per_s shows what more learners buy per second of wall time.
  auto* scaling = benchmark::RegisterBenchmark("BM_LearnerScaling/pcpo", BM_Iteration, "pcpo");
  scaling->ArgNames({"learners", "steps", "threads"})->Unit(benchmark::kMillisecond)->UseRealTime();
  for (const int learners : {1, 2, 4, 8, 16})
    for (const int threads : {1, 2}) scaling->Args({learners, 16, threads});
  return true;
}();

}  // namespace
