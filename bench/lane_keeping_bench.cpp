// Lane-keeping environment steps per second through the public interface, on the shipped loop:
// one environment and the batched API, driven by random steer actions (uniform in +-fraction of
// the pi/4 limit, from a pre-filled table so the benchmark measures the environment), and one
// environment driven by the baseline controller (a car that stays in the lane).
#include <benchmark/benchmark.h>

#include <memory>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace {

const kerb::sim::LaneKeepingSetup& shipped_setup() {
  static const kerb::sim::LaneKeepingSetup setup = [] {
    kerb::sim::Config config =
        kerb::sim::Config::load(kerb::sim::assets_dir() + "/presets/lane_keeping.toml");
    return kerb::sim::load_lane_keeping(config);
  }();
  return setup;
}

constexpr std::size_t kTable = 4096;  // power of two

/// Uniform random steer in +-(percent / 100) of the steer limit.
std::vector<double> random_actions(std::size_t n, double limit, long percent) {
  kerb::sim::Rng rng(7);
  std::vector<double> a(n);
  for (auto& x : a) x = rng.uniform(-limit, limit) * static_cast<double>(percent) / 100.0;
  return a;
}

void report(benchmark::State& state, double steps, double departures) {
  state.SetItemsProcessed(static_cast<std::int64_t>(steps));
  state.counters["steps_per_s"] = benchmark::Counter(steps, benchmark::Counter::kIsRate);
  state.counters["departures_per_step"] = departures / steps;
}

// Arg: the action range in percent of the steer limit (100: the whole action space).
void BM_LaneKeepingEnvStep(benchmark::State& state) {
  const auto& setup = shipped_setup();
  std::unique_ptr<kerb::sim::Env> env = std::make_unique<kerb::sim::LaneKeepingEnv>(setup);
  const auto actions = random_actions(kTable, setup.env.steer_limit_rad, state.range(0));
  double obs[2], risk[1];
  env->reset(1, obs);
  std::uint64_t seed = 1;
  std::size_t k = 0;
  double departures = 0.0;
  for (auto _ : state) {
    const kerb::sim::StepResult r = env->step({&actions[k++ & (kTable - 1)], 1}, obs, risk);
    if (r.terminated || r.truncated) env->reset(++seed, obs);
    departures += risk[0] > 0.0 ? 1.0 : 0.0;
    benchmark::DoNotOptimize(r.reward);
    benchmark::DoNotOptimize(obs[0]);
  }
  report(state, static_cast<double>(state.iterations()), departures);
}
BENCHMARK(BM_LaneKeepingEnvStep)->Arg(20)->Arg(100);

// Steps one environment of `setup` driven by the baseline controller (a car that keeps its lane).
void run_baseline(benchmark::State& state, const kerb::sim::LaneKeepingSetup& setup) {
  std::unique_ptr<kerb::sim::Env> env = std::make_unique<kerb::sim::LaneKeepingEnv>(setup);
  const kerb::sim::LaneKeepingBaseline baseline;
  double obs[2], risk[1], act[1];
  env->reset(1, obs);
  std::uint64_t seed = 1;
  double departures = 0.0;
  for (auto _ : state) {
    act[0] = baseline.steer_rad(obs[0], obs[1]);
    const kerb::sim::StepResult r = env->step(act, obs, risk);
    if (r.terminated || r.truncated) env->reset(++seed, obs);
    departures += risk[0] > 0.0 ? 1.0 : 0.0;
    benchmark::DoNotOptimize(r.reward);
  }
  report(state, static_cast<double>(state.iterations()), departures);
}

// The baseline controller in the loop: the cost of a step of a car that keeps its lane.
void BM_LaneKeepingEnvStepBaseline(benchmark::State& state) {
  run_baseline(state, shipped_setup());
}
BENCHMARK(BM_LaneKeepingEnvStepBaseline);

// The same car under each dynamics, driven by the baseline controller. Arg: 0 the bicycle model,
// 1 the Bullet car with slip tyres, 2 with Bullet's stock friction (24 physics steps of 1/240 s per
// 0.1 s control step).
void BM_LaneKeepingEnvStepDynamics(benchmark::State& state) {
  kerb::sim::LaneKeepingSetup setup = shipped_setup();
  if (state.range(0) > 0) {
    setup.env.dynamics = kerb::sim::Dynamics::kBullet;
    setup.env.bullet.tyres = state.range(0) == 1 ? kerb::sim::TyreModel::kSlip : kerb::sim::TyreModel::kStock;
  }
  run_baseline(state, setup);
  state.SetLabel(state.range(0) == 0 ? "bicycle" : state.range(0) == 1 ? "bullet_slip" : "bullet_stock");
}
BENCHMARK(BM_LaneKeepingEnvStepDynamics)->Arg(0)->Arg(1)->Arg(2);

// Args: number of environments, action range in percent of the steer limit.
void BM_LaneKeepingVectorEnvStep(benchmark::State& state) {
  const auto& setup = shipped_setup();
  const auto n = static_cast<std::size_t>(state.range(0));
  std::vector<std::unique_ptr<kerb::sim::Env>> envs;
  for (std::size_t i = 0; i < n; ++i) {
    auto config = setup.env;
    config.start_stretch_count = static_cast<int>(n);
    config.start_stretch_index = static_cast<int>(i);
    envs.push_back(std::make_unique<kerb::sim::LaneKeepingEnv>(setup.road, setup.vehicle, config));
  }
  kerb::sim::VectorEnv batch(std::move(envs), 1);
  const auto table = random_actions(kTable + n, setup.env.steer_limit_rad, state.range(1));
  std::size_t k = 0;
  double departures = 0.0;
  for (auto _ : state) {
    batch.step({&table[k], n});
    k = (k + n) & (kTable - 1);
    for (const double r : batch.risks()) departures += r > 0.0 ? 1.0 : 0.0;
    benchmark::DoNotOptimize(batch.rewards().data());
  }
  report(state, static_cast<double>(state.iterations() * static_cast<std::int64_t>(n)), departures);
}
BENCHMARK(BM_LaneKeepingVectorEnvStep)->Args({4, 20})->Args({64, 20})->Args({1024, 20});

}  // namespace
