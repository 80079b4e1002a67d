// The shipped lane-keeping preset as a Trainer, for the algorithm tests (PPO, CPO, Parallel CPO).
#pragma once

#include <memory>
#include <string>

#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace kerb::algorithms::test_support {

/// The preset's environment and training settings, and the config to build algorithms from.
struct TrainingSetup {
  sim::Config config;
  sim::LaneKeepingSetup lane;
  TrainerConfig train;
};

/// The shipped preset: the paper's settings.
inline TrainingSetup shipped() {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  sim::LaneKeepingSetup lane = sim::load_lane_keeping(config);
  TrainerConfig train = load_trainer_config(config);
  return TrainingSetup{std::move(config), std::move(lane), train};
}

/// A trainer of algorithm `algo` ("ppo", "cpo", "pcpo") on the setup, learner i starting on its own
/// stretch of the loop (as `kerb train` does).
inline std::unique_ptr<Trainer> make_trainer(TrainingSetup& s, int threads, const std::string& algo = "ppo") {
  auto make_env = [lane = s.lane](std::size_t i, std::size_t n) -> std::unique_ptr<sim::Env> {
    sim::LaneKeepingConfig c = lane.env;
    if (i < n) {
      c.start_stretch_count = static_cast<int>(n);
      c.start_stretch_index = static_cast<int>(i);
    }
    return std::make_unique<sim::LaneKeepingEnv>(lane.road, lane.vehicle, c);
  };
  const auto probe = make_env(0, 1);
  const agents::GaussianPolicy sizes(2, probe->spec().action_low, probe->spec().action_high, s.train.policy);
  return std::make_unique<Trainer>(
      s.train, make_env, make_algorithm(algo, s.config, sizes.param_count(), s.train.risk_limit), threads);
}

}  // namespace kerb::algorithms::test_support
