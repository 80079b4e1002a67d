// Lane-keeping environment steps per second through the public interface, on the shipped loop,
// with uniformly random steer actions: one environment, and the batched API.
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
    auto s = kerb::sim::load_lane_keeping(config);
    return s;
  }();
  return setup;
}

// Random actions are drawn in the loop (a few ns) from a pre-filled table so the benchmark measures
// the environment; the table covers the whole action range, so episodes see departures and recoveries.
std::vector<double> random_actions(std::size_t n, double limit) {
  kerb::sim::Rng rng(7);
  std::vector<double> a(n);
  for (auto& x : a)
    x = rng.uniform(-limit, limit) * 0.2;  // +-pi/20: random steering that mostly stays on the road
  return a;
}

void BM_LaneKeepingEnvStep(benchmark::State& state) {
  const auto& setup = shipped_setup();
  std::unique_ptr<kerb::sim::Env> env = std::make_unique<kerb::sim::LaneKeepingEnv>(setup);
  const auto actions = random_actions(4096, setup.env.steer_limit_rad);
  double obs[2], risk[1];
  env->reset(1, obs);
  std::uint64_t seed = 1;
  std::size_t k = 0;
  for (auto _ : state) {
    const kerb::sim::StepResult r = env->step({&actions[k++ & 4095], 1}, obs, risk);
    if (r.terminated || r.truncated) env->reset(++seed, obs);
    benchmark::DoNotOptimize(r.reward);
    benchmark::DoNotOptimize(obs[0]);
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["steps_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LaneKeepingEnvStep);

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
  const auto table = random_actions(4096 + n, setup.env.steer_limit_rad);
  std::size_t k = 0;
  for (auto _ : state) {
    batch.step({&table[k], n});
    k = (k + n) & 4095;
    benchmark::DoNotOptimize(batch.rewards().data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(n));
  state.counters["steps_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * n), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LaneKeepingVectorEnvStep)->Arg(4)->Arg(64)->Arg(1024);

}  // namespace
