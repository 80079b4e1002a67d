// The intersection evaluation (see intersection_evaluation.hpp).
#include "kerb/studies/intersection_evaluation.hpp"

#include <algorithm>
#include <cmath>
#include <span>

#include "kerb/sim/config.hpp"
#include "kerb/sim/rng.hpp"
#include "kerb/sim/rollout.hpp"

namespace kerb::studies {

using sim::ConfigError;
using sim::IntersectionEnv;
using sim::IntersectionInfo;
using sim::IntersectionPolicy;
using sim::IntersectionSetup;
using sim::IntersectionState;
using sim::kIntersectionVehicles;
using sim::Rng;
using sim::Rollout;
using sim::RolloutEnd;
using sim::RolloutStep;

IntersectionEvaluation evaluate_intersection(const IntersectionSetup& setup, const IntersectionPolicy& policy,
                                             int episodes, std::uint64_t seed) {
  IntersectionEvaluation ev;
  IntersectionEnv env(setup);
  Rng seeds(seed);
  double sum_return = 0.0, sum_return_sq = 0.0, sum_risk = 0.0, sum_passed = 0.0, control_periods = 0.0;
  std::vector<double> obs(env.spec().observation_dim());
  std::array<double, 1> risk{};
  std::array<double, kIntersectionVehicles> act{};
  Rollout rollout(env, obs, act, risk);
  const auto accelerate = [&](std::span<const double> o, std::span<double> a) {
    const std::array<double, kIntersectionVehicles> accel = policy(o, env.state());
    std::copy(accel.begin(), accel.end(), a.begin());
  };
  const auto count = [&](const RolloutStep& step) {
    sum_risk += step.risk[0];
    ++ev.steps;
  };
  ev.per_episode.reserve(static_cast<std::size_t>(std::max(episodes, 0)));
  for (int k = 0; k < episodes; ++k) {
    rollout.reset(seeds.next_u64());
    IntersectionEpisode episode;
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
      episode.start_distance_m[i] = env.distance_to_middle_m(i);
      episode.start_speed_mps[i] = env.state().speed_mps[i];
    }
    if (rollout.run(accelerate, count).end == RolloutEnd::kFailed) {
      throw ConfigError("evaluation: the policy returned a non-finite acceleration");
    }
    // How it ended: the environment's facts about its last step.
    const IntersectionInfo& info = env.info();
    control_periods += info.episode_step;
    episode.control_periods = info.episode_step;
    episode.vehicles_passed = info.vehicles_passed;
    episode.collision = info.collision;
    episode.collided_a = info.collided_a;
    episode.collided_b = info.collided_b;
    ev.collisions += info.collision ? 1 : 0;
    ev.successes += info.success ? 1 : 0;
    ev.timeouts += rollout.last().result.truncated ? 1 : 0;
    sum_passed += info.vehicles_passed;
    const double episode_return = rollout.result().episode_return;
    sum_return += episode_return;
    sum_return_sq += episode_return * episode_return;
    episode.episode_return = episode_return;
    ev.per_episode.push_back(episode);
    ++ev.episodes;
  }
  if (ev.episodes > 0) {
    const double n = ev.episodes;
    ev.mean_return = sum_return / n;
    ev.std_return = std::sqrt(std::max(0.0, sum_return_sq / n - ev.mean_return * ev.mean_return));
    ev.mean_episode_steps = control_periods / n;
    ev.mean_risk_per_episode = sum_risk / n;
    ev.mean_vehicles_passed = sum_passed / n;
  }
  return ev;
}

double constant_speed_collision_share(const IntersectionSetup& setup, int episodes, std::uint64_t seed) {
  if (episodes <= 0) return 0.0;
  const auto ev = evaluate_intersection(
      setup, [](std::span<const double>, const IntersectionState&) { return std::array<double, 3>{}; },
      episodes, seed);
  return static_cast<double>(ev.collisions) / ev.episodes;
}

}  // namespace kerb::studies
