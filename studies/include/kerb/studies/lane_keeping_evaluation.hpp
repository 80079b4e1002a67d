// The evaluation of a lane-keeping policy: episodes from seeded starts, rolled out with
// sim::Rollout, and their metrics (return, lateral offset, departures, the linear-tyre range).
#pragma once

#include <cstdint>

#include "kerb/sim/lane_keeping.hpp"

namespace kerb::studies {

/// Metrics of lane-keeping evaluation episodes.
struct LaneKeepingEvaluation {
  int episodes = 0;                           ///< episodes run
  long steps = 0;                             ///< steps over all episodes
  double mean_return = 0.0;                   ///< mean undiscounted episode return
  double std_return = 0.0;                    ///< standard deviation of episode returns
  double mean_abs_lateral_m = 0.0;            ///< mean |d| over all steps, m
  double max_abs_lateral_m = 0.0;             ///< max |d| over all steps, m
  double mean_abs_heading_error_rad = 0.0;    ///< mean |e| over all steps, rad
  long departures = 0;                        ///< lane departures over all episodes
  double mean_risk_per_episode = 0.0;         ///< undiscounted risk per episode
  double beyond_linear_tyres_fraction = 0.0;  ///< share of steps with |a_y| above the linear-tyre limit
  double max_abs_lateral_accel_mps2 = 0.0;    ///< largest |a_y|, m/s^2
};

/// Runs `episodes` full episodes (to the time limit, or termination) with seeds from sim::Rng(seed);
/// episode k starts in stretch k % start_stretch_count of the loop. Throws sim::ConfigError when the
/// policy returns a non-finite steer angle.
LaneKeepingEvaluation evaluate_lane_keeping(const sim::LaneKeepingSetup& setup,
                                            const sim::LaneKeepingPolicy& policy, int episodes,
                                            std::uint64_t seed);

}  // namespace kerb::studies
