// The lane-keeping evaluation (see lane_keeping_evaluation.hpp).
#include "kerb/studies/lane_keeping_evaluation.hpp"

#include <algorithm>
#include <cmath>
#include <span>

#include "kerb/sim/config.hpp"
#include "kerb/sim/rng.hpp"
#include "kerb/sim/rollout.hpp"

namespace kerb::studies {

using sim::ConfigError;
using sim::LaneKeepingConfig;
using sim::LaneKeepingEnv;
using sim::LaneKeepingInfo;
using sim::LaneKeepingPolicy;
using sim::LaneKeepingSetup;
using sim::Rng;
using sim::Rollout;
using sim::RolloutEnd;
using sim::RolloutResult;
using sim::RolloutStep;

LaneKeepingEvaluation evaluate_lane_keeping(const LaneKeepingSetup& setup, const LaneKeepingPolicy& policy,
                                            int episodes, std::uint64_t seed) {
  LaneKeepingEvaluation ev;
  Rng seeds(seed);
  double sum_return = 0.0, sum_return_sq = 0.0, sum_abs_d = 0.0, sum_abs_e = 0.0, sum_risk = 0.0;
  long beyond = 0;
  double obs[2], risk[2], act[1];
  const auto steer = [&](std::span<const double> o, std::span<double> a) { a[0] = policy(o[0], o[1]); };
  for (int k = 0; k < episodes; ++k) {
    LaneKeepingConfig config = setup.env;
    config.start_stretch_index = k % config.start_stretch_count;
    LaneKeepingEnv env(setup.road, setup.vehicle, config);
    Rollout rollout(env, obs, act, std::span<double>(risk, env.spec().risk_dim()));
    const RolloutResult episode = rollout.run(seeds.next_u64(), steer, [&](const RolloutStep& step) {
      const LaneKeepingInfo& info = env.info();
      sum_risk += step.risk[0];
      sum_abs_d += std::abs(info.lateral_m);
      sum_abs_e += std::abs(info.heading_error_rad);
      ev.max_abs_lateral_m = std::max(ev.max_abs_lateral_m, std::abs(info.lateral_m));
      ev.max_abs_lateral_accel_mps2 =
          std::max(ev.max_abs_lateral_accel_mps2, std::abs(info.lateral_accel_mps2));
      beyond += info.beyond_linear_tyres ? 1 : 0;
      ev.departures += info.departed ? 1 : 0;
      ++ev.steps;
    });
    if (episode.end == RolloutEnd::kFailed)
      throw ConfigError("evaluation: the policy returned a non-finite steer angle");
    const double episode_return = episode.episode_return;
    sum_return += episode_return;
    sum_return_sq += episode_return * episode_return;
    ++ev.episodes;
  }
  if (ev.episodes > 0) {
    const double n = ev.episodes, steps = static_cast<double>(ev.steps);
    ev.mean_return = sum_return / n;
    ev.std_return = std::sqrt(std::max(0.0, sum_return_sq / n - ev.mean_return * ev.mean_return));
    ev.mean_abs_lateral_m = sum_abs_d / steps;
    ev.mean_abs_heading_error_rad = sum_abs_e / steps;
    ev.mean_risk_per_episode = sum_risk / n;
    ev.beyond_linear_tyres_fraction = static_cast<double>(beyond) / steps;
  }
  return ev;
}

}  // namespace kerb::studies
