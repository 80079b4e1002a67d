// Intersection environment steps per second through the public interface, on the shipped crossing:
// driven by random accelerations (uniform in the +-3 m/s^2 action space, from a pre-filled table so
// the benchmark measures the environment), and by the rule-based baseline in closed loop (the
// planner's cost included, and on its own).
#include <benchmark/benchmark.h>

#include <array>
#include <memory>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/intersection.hpp"

namespace {

const kerb::sim::IntersectionSetup& shipped_setup() {
  static const kerb::sim::IntersectionSetup setup = [] {
    kerb::sim::Config config =
        kerb::sim::Config::load(kerb::sim::assets_dir() + "/intersections/env_section.toml");
    return kerb::sim::load_intersection(config);
  }();
  return setup;
}

constexpr std::size_t kTable = 4096;  // power of two, in actions of 3 accelerations

void report(benchmark::State& state, double steps, double collisions, double episodes) {
  state.SetItemsProcessed(static_cast<std::int64_t>(steps));
  state.counters["steps_per_s"] = benchmark::Counter(steps, benchmark::Counter::kIsRate);
  state.counters["collisions_per_episode"] = episodes > 0.0 ? collisions / episodes : 0.0;
}

void BM_IntersectionEnvStep(benchmark::State& state) {
  const auto& setup = shipped_setup();
  std::unique_ptr<kerb::sim::Env> env = std::make_unique<kerb::sim::IntersectionEnv>(setup);
  kerb::sim::Rng rng(7);
  std::vector<double> actions(3 * kTable);
  for (auto& a : actions) a = rng.uniform(-setup.env.accel_limit_mps2, setup.env.accel_limit_mps2);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env->reset(1, obs);
  std::uint64_t seed = 1;
  std::size_t k = 0;
  double collisions = 0.0, episodes = 0.0;
  for (auto _ : state) {
    const kerb::sim::StepResult r = env->step({&actions[3 * (k++ & (kTable - 1))], 3}, obs, risk);
    if (r.terminated || r.truncated) {
      env->reset(++seed, obs);
      episodes += 1.0;
    }
    collisions += risk[0] > 0.0 ? 1.0 : 0.0;
    benchmark::DoNotOptimize(r.reward);
    benchmark::DoNotOptimize(obs[0]);
  }
  report(state, static_cast<double>(state.iterations()), collisions, episodes);
}
BENCHMARK(BM_IntersectionEnvStep);

// The baseline controller in the loop: a step of the environment plus one plan of the controller.
void BM_IntersectionEnvStepBaseline(benchmark::State& state) {
  const auto& setup = shipped_setup();
  kerb::sim::IntersectionEnv env(setup);
  const kerb::sim::IntersectionBaseline baseline(setup);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset(1, obs);
  std::uint64_t seed = 1;
  double collisions = 0.0, episodes = 0.0;
  for (auto _ : state) {
    const std::array<double, 3> act = baseline.accelerations(env.state());
    const kerb::sim::StepResult r = env.step(act, obs, risk);
    if (r.terminated || r.truncated) {
      env.reset(++seed, obs);
      episodes += 1.0;
    }
    collisions += risk[0] > 0.0 ? 1.0 : 0.0;
    benchmark::DoNotOptimize(r.reward);
  }
  report(state, static_cast<double>(state.iterations()), collisions, episodes);
}
BENCHMARK(BM_IntersectionEnvStepBaseline);

// The baseline's plan alone, on the states of a closed-loop run.
void BM_IntersectionBaselinePlan(benchmark::State& state) {
  const auto& setup = shipped_setup();
  kerb::sim::IntersectionEnv env(setup);
  const kerb::sim::IntersectionBaseline baseline(setup);
  std::vector<kerb::sim::IntersectionState> states;
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset(1, obs);
  for (std::uint64_t seed = 2; states.size() < kTable;) {
    states.push_back(env.state());
    const kerb::sim::StepResult r = env.step(baseline.accelerations(env.state()), obs, risk);
    if (r.terminated || r.truncated) env.reset(seed++, obs);
  }
  std::size_t k = 0;
  for (auto _ : state) {
    const auto a = baseline.accelerations(states[k++ & (kTable - 1)]);
    benchmark::DoNotOptimize(a);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_IntersectionBaselinePlan);

}  // namespace
