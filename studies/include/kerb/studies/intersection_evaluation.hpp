// The evaluation of an intersection policy: episodes from seeded starts, rolled out with
// sim::Rollout, each episode's start and end, and their metrics (return, collisions, successes).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "kerb/sim/intersection.hpp"

namespace kerb::studies {

/// One evaluation episode: its start and how it ended.
struct IntersectionEpisode {
  std::array<double, sim::kIntersectionVehicles> start_distance_m{};  ///< l_i at the start, m
  std::array<double, sim::kIntersectionVehicles> start_speed_mps{};   ///< v_i at the start, m/s
  double episode_return = 0.0;                                        ///< undiscounted return
  int control_periods = 0;                                            ///< length, control periods
  int vehicles_passed = 0;                                            ///< vehicles past their exits
  bool collision = false;                                             ///< ended by a collision
  int collided_a = -1, collided_b = -1;  ///< the colliding vehicles (0-based), or -1
};

/// Metrics of intersection evaluation episodes.
struct IntersectionEvaluation {
  int episodes = 0;                              ///< episodes run
  long steps = 0;                                ///< steps over all episodes
  double mean_return = 0.0;                      ///< mean undiscounted episode return
  double std_return = 0.0;                       ///< standard deviation of episode returns
  long collisions = 0;                           ///< episodes ended by a collision
  long successes = 0;                            ///< episodes in which every vehicle passed
  long timeouts = 0;                             ///< episodes cut by the time limit
  double mean_episode_steps = 0.0;               ///< mean episode length, control periods
  double mean_risk_per_episode = 0.0;            ///< undiscounted risk per episode
  double mean_vehicles_passed = 0.0;             ///< vehicles passed per episode
  std::vector<IntersectionEpisode> per_episode;  ///< every episode, in order
};

/// Runs `episodes` full episodes with reset seeds from sim::Rng(seed) (the k-th draw for episode k).
/// Throws sim::ConfigError when the policy returns a non-finite acceleration.
IntersectionEvaluation evaluate_intersection(const sim::IntersectionSetup& setup,
                                             const sim::IntersectionPolicy& policy, int episodes,
                                             std::uint64_t seed);

/// Share of the random starts of evaluate_intersection(setup, ..., episodes, seed) in which driving all
/// three vehicles at their constant start speed (zero acceleration) ends in a collision.
double constant_speed_collision_share(const sim::IntersectionSetup& setup, int episodes, std::uint64_t seed);

}  // namespace kerb::studies
