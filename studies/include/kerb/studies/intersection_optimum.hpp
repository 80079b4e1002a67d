// The optimal return of the intersection task, by an exact search over a restricted
// class of open-loop plans run through the real IntersectionEnv (so collisions, clamps and rewards are
// exactly the task's).
//
// The plan class. Every vehicle i follows a profile of its own: brake at -level for b_i steps (level in
// OptimumSearchOptions::brake_levels_mps2, b_i in 0..max_brake_steps; the speed is clamped at
// speed_min, so a long brake ends in a hold at the floor), then hold its speed (a = 0) for h_i steps
// (h_i in {0} + hold_steps), then full throttle (+accel_limit) to its exit. b_i = h_i = 0 is full
// throttle. Profiles that give the same actions up to the vehicle's exit are kept once. The class is the
// product of the three vehicles' profile sets; the default (one level, accel_limit; no hold) is
// "brake at -a_max for b_i steps, then +a_max".
//
// The search. A plan in which every vehicle passes returns 40 - T (T: the step at which the last one
// passes), so maximizing the return is minimizing T = max_i T_i, T_i the exit step of vehicle i on its
// own (exact: the same per-step motion as the environment). Plans are visited level by level, T from
// the all-full-throttle plan's T upwards; the first collision-free plan of a level is optimal in the
// class and ends the search. Collisions prune: a collision of vehicles a and b at step k depends on
// their actions of steps < k only (a vehicle's motion does not depend on the others), so every plan
// sharing those two prefixes collides too (at step k or earlier) and is not simulated.
//
// What it bounds. The class is a subset of all action sequences, so its optimum is a LOWER bound on
// the true optimal return of the start, and "no collision-free plan in the class" is an UPPER bound on
// "a collision cannot be avoided at all". How tight: over 1000 seeded starts (seed 1) of the preset
// the default class gives -2.291 on the 999 starts with a collision-free plan; the finer class
// (brake -3 or -1.5 m/s^2, hold 0/5/10/20 steps) gains 0.090 on average over the first 200 (at most
// one step, on 18 of them) and makes no further start collision-free; the one start without a
// collision-free plan has none in a class with four brake levels, five holds and b <= 100 either, and
// the rule-based baseline collides on it too; the optimum is never below the baseline's return
// (test IntersectionOptimum.DISABLED_ExpectationOverOneThousandStarts prints these figures).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "kerb/sim/intersection.hpp"

namespace kerb::studies {

/// The plan class and the search's limits.
struct OptimumSearchOptions {
  int max_brake_steps = 60;                    ///< b_i in 0..this (6 s at 0.1 s per step)
  std::vector<double> brake_levels_mps2 = {};  ///< braking decelerations (> 0); empty: {accel_limit}
  std::vector<int> hold_steps = {};            ///< hold-phase lengths besides 0 (e.g. {5, 10, 20})
  long max_plans = 2'000'000;                  ///< plans simulated before giving up, per start
};

/// One vehicle's open-loop profile: brake at -brake_mps2 for brake_steps, hold for hold_steps, then
/// full throttle.
struct VehicleProfile {
  double brake_mps2 = 0.0;  ///< deceleration of the brake phase (> 0), m/s^2
  int brake_steps = 0;      ///< b_i
  int hold_steps = 0;       ///< h_i
  int exit_step = 0;        ///< the step in which it passes its exit on its own (1-based)
};

/// The result of a search on one start.
struct IntersectionOptimum {
  bool collision_free = false;  ///< some plan of the class is collision-free (and every vehicle passes)
  bool exhausted = true;        ///< false: max_plans was reached (the answer is then partial)
  double best_return = 0.0;     ///< best undiscounted return among collision-free plans (if any)
  int best_steps = 0;           ///< its episode length, steps
  std::array<VehicleProfile, sim::kIntersectionVehicles> best_plan{};  ///< its profiles
  double best_colliding_return = 0.0;   ///< without a collision-free plan: the best colliding return seen
  double full_throttle_return = 0.0;    ///< the all-full-throttle plan's return
  bool full_throttle_collides = false;  ///< the all-full-throttle plan collides
  long plans_simulated = 0;             ///< plans run through the environment
  long plans_visited = 0;               ///< pairs (vehicles 1, 2) and plans considered (simulated or pruned)
};

/// Searches the start sim::IntersectionEnv::reset(reset_seed) draws.
IntersectionOptimum search_intersection_optimum(const sim::IntersectionSetup& setup, std::uint64_t reset_seed,
                                                const OptimumSearchOptions& options = {});

/// Searches a scripted start (sim::IntersectionEnv::reset_to's arguments; throws as it does).
IntersectionOptimum search_intersection_optimum(
    const sim::IntersectionSetup& setup,
    const std::array<double, sim::kIntersectionVehicles>& distance_to_middle_m,
    const std::array<double, sim::kIntersectionVehicles>& speed_mps,
    const OptimumSearchOptions& options = {});

/// The return of running an open-loop plan from the environment's current state (for checks). The
/// environment must decide every control period (action_repeat 1; std::invalid_argument otherwise).
double run_intersection_plan(sim::IntersectionEnv& env,
                             const std::array<VehicleProfile, sim::kIntersectionVehicles>& plan,
                             bool* collided = nullptr);

/// The search over the starts of evaluate_intersection(setup, ..., episodes, seed).
struct IntersectionOptimumSummary {
  int episodes = 0;                            ///< starts searched
  int collision_free_starts = 0;               ///< starts with a collision-free plan in the class
  int cut_starts = 0;                          ///< starts whose search hit max_plans (partial answers)
  double mean_optimal_return = 0.0;            ///< mean best return over the collision-free starts
  double mean_return_all = 0.0;                ///< mean over all starts (the others at best colliding return)
  double no_collision_free_share = 0.0;        ///< share without a collision-free plan: an UPPER bound on
                                               ///< the share in which a collision is unavoidable
  double mean_full_throttle_return = 0.0;      ///< mean return of the all-full-throttle plan
  double full_throttle_collision_share = 0.0;  ///< share in which all-full-throttle collides
  long plans_simulated = 0;                    ///< over all starts
  double seconds = 0.0;                        ///< wall time of the whole estimate, s
  std::vector<IntersectionOptimum> per_start;  ///< one per start, in episode order
};

/// Episode k's reset seed is the k-th draw of Rng(seed), as in evaluate_intersection.
IntersectionOptimumSummary estimate_intersection_optimum(const sim::IntersectionSetup& setup, int episodes,
                                                         std::uint64_t seed,
                                                         const OptimumSearchOptions& options = {});

}  // namespace kerb::studies
