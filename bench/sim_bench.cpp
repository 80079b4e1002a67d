// The parts of a lane-keeping step on their own: the bicycle model's step and the road projection.
#include <benchmark/benchmark.h>

#include <cmath>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/road.hpp"

namespace {

void BM_BicycleModelStep(benchmark::State& state) {
  const kerb::sim::BicycleModel model(kerb::sim::VehicleParams{}, 50.0 / 3.6, 0.1);
  kerb::sim::BicycleState s;
  double steer = 0.01;
  for (auto _ : state) {
    benchmark::DoNotOptimize(model.step(s, steer));
    steer = -steer;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_BicycleModelStep);

// Projection of a point that advances ~1.39 m (one 0.1 s step at 50 km/h) along the shipped loop,
// 0.5 m off the centre line, with the previous projection's index as the hint.
void BM_RoadProject(benchmark::State& state) {
  const auto road = kerb::sim::Road::load_csv(kerb::sim::assets_dir() + "/roads/test_field.csv");
  double s = 0.0;
  std::size_t hint = 0;
  for (auto _ : state) {
    s += 50.0 / 3.6 * 0.1;
    if (s > road.length_m()) s -= road.length_m();
    const kerb::sim::CentreSample c = road.at(s);
    const auto p = road.project(c.x_m - 0.5 * c.sin_heading, c.y_m + 0.5 * c.cos_heading, hint);
    hint = p.index;
    benchmark::DoNotOptimize(p.lateral_m);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RoadProject);

}  // namespace
