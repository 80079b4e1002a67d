// The intersection task's optimum over a class of open-loop plans (see intersection_optimum.hpp).
#include "kerb/studies/intersection_optimum.hpp"

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <limits>
#include <map>
#include <span>
#include <stdexcept>
#include <unordered_set>
#include <utility>

#include "kerb/sim/rng.hpp"
#include "kerb/sim/rollout.hpp"

namespace kerb::studies {

using sim::clamped_advance_m;
using sim::IntersectionConfig;
using sim::IntersectionEnv;
using sim::IntersectionInfo;
using sim::IntersectionSetup;
using sim::kIntersectionMaxObservation;
using sim::kIntersectionVehicles;
using sim::Rng;
using sim::Rollout;

namespace {

constexpr double kIgnored = 1e300;  // the "action" of a vehicle past its exit (ignored by the env)

/// The task's environment deciding every control period: the optimum is the task's, whatever the
/// action repeat a policy is trained with (a policy holding its actions can at best match it).
IntersectionEnv control_period_env(const IntersectionSetup& setup) {
  IntersectionConfig c = setup.env;
  c.action_repeat = 1;
  c.observation_conflict_gap_scale_s = 0.0;  // plans need no observation: positions and speeds only
  return IntersectionEnv(setup.layout, c);
}

/// One vehicle's profile with its actions up to its exit (isolated motion, the env's arithmetic).
struct Candidate {
  VehicleProfile profile;
  std::vector<double> actions;  // one per step until (and including) the exit step
};

double profile_action(const VehicleProfile& p, int t, double accel_limit) {
  if (t < p.brake_steps) return -p.brake_mps2;
  if (t < p.brake_steps + p.hold_steps) return 0.0;
  return accel_limit;
}

/// Profiles of vehicle i from the env's current state, deduplicated, sorted by exit step then delay.
std::vector<Candidate> vehicle_candidates(const IntersectionEnv& env, std::size_t i,
                                          const OptimumSearchOptions& options) {
  const IntersectionConfig& c = env.config();
  std::vector<double> levels = options.brake_levels_mps2;
  if (levels.empty()) levels.push_back(c.accel_limit_mps2);
  std::vector<int> holds = {0};
  for (const int h : options.hold_steps) {
    if (h > 0) holds.push_back(h);
  }
  const double exit = env.layout().paths[i].exit_s_m();
  std::map<std::vector<double>, std::size_t> seen;
  std::vector<Candidate> out;
  for (const double level : levels) {
    for (int b = 0; b <= options.max_brake_steps; ++b) {
      for (const int h : holds) {
        if (b == 0 && level != levels.front()) continue;  // no brake phase: the level does not matter
        Candidate cand;
        cand.profile = VehicleProfile{level, b, h, 0};
        double s = env.state().s_m[i], v = env.state().speed_mps[i];
        for (int t = 0; t < c.max_episode_steps; ++t) {
          const double a = std::clamp(profile_action(cand.profile, t, c.accel_limit_mps2),
                                      -c.accel_limit_mps2, c.accel_limit_mps2);
          cand.actions.push_back(a);
          double v_end = v;
          s += clamped_advance_m(v, a, c.control_period_s, c.speed_min_mps, c.speed_max_mps, v_end);
          v = v_end;
          if (s > exit) {
            cand.profile.exit_step = t + 1;
            break;
          }
        }
        if (cand.profile.exit_step == 0) continue;  // does not pass within the time limit
        if (seen.contains(cand.actions)) continue;  // the same actions as a simpler profile
        seen.emplace(cand.actions, out.size());
        out.push_back(std::move(cand));
      }
    }
  }
  std::stable_sort(out.begin(), out.end(), [](const Candidate& x, const Candidate& y) {
    const int dx = x.profile.brake_steps + x.profile.hold_steps;
    const int dy = y.profile.brake_steps + y.profile.hold_steps;
    return std::pair(x.profile.exit_step, dx) < std::pair(y.profile.exit_step, dy);
  });
  return out;
}

/// prefix[p * (K + 1) + k]: an id shared by exactly the candidates whose first k actions match p's.
std::vector<int> prefix_ids(const std::vector<Candidate>& cands, int max_steps) {
  const auto k_count = static_cast<std::size_t>(max_steps) + 1;
  std::vector<int> ids(cands.size() * k_count, 0);
  for (std::size_t k = 1; k < k_count; ++k) {
    std::map<std::pair<int, double>, int> next;
    for (std::size_t p = 0; p < cands.size(); ++p) {
      const double a = k - 1 < cands[p].actions.size() ? cands[p].actions[k - 1] : kIgnored;
      const auto key = std::pair(ids[p * k_count + k - 1], a);
      const auto [it, inserted] = next.emplace(key, static_cast<int>(next.size()));
      ids[p * k_count + k] = it->second;
    }
  }
  return ids;
}

/// Rolls a plan out on `env` from its current state to the episode's end: vehicle i's action at
/// control period t is action_at(i, t). Returns the return.
template <class ActionAt>
double roll_out_plan(IntersectionEnv& env, ActionAt&& action_at) {
  std::array<double, kIntersectionMaxObservation> obs_buffer{};
  std::array<double, 1> risk{};
  std::array<double, kIntersectionVehicles> act{};
  Rollout rollout(env, {obs_buffer.data(), env.spec().observation_dim()}, act, risk);
  rollout.start_from_current_state();  // (the plan never reads the observation)
  std::size_t t = 0;                   // the step
  const auto plan_actions = [&](std::span<const double>, std::span<double> a) {
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) a[i] = action_at(i, t);
    ++t;
  };
  return rollout.run(plan_actions).episode_return;
}

/// Runs the plan of candidate actions from a copy of the start; returns the return, writes the
/// collision step (0: none) and whether every vehicle passed.
double simulate(const IntersectionEnv& start, const std::array<const Candidate*, kIntersectionVehicles>& plan,
                int& collision_step, bool& success, int& steps, IntersectionInfo& info) {
  IntersectionEnv env = start;
  const double lim = env.config().accel_limit_mps2;
  const double ret = roll_out_plan(env, [&](std::size_t i, std::size_t t) {
    const auto& actions = plan[i]->actions;
    return t < actions.size() ? actions[t] : lim;
  });
  collision_step = 0;
  if (env.info().collision) collision_step = env.info().episode_step;
  success = env.info().success;
  steps = env.info().episode_step;
  info = env.info();
  return ret;
}

IntersectionOptimum search_from(const IntersectionEnv& start, const OptimumSearchOptions& options) {
  if (options.max_brake_steps < 0)
    throw std::invalid_argument("optimum search: max_brake_steps must be >= 0");
  for (const double level : options.brake_levels_mps2) {
    if (!(level > 0.0)) throw std::invalid_argument("optimum search: brake levels must be > 0");
  }
  const int max_steps = start.config().max_episode_steps;
  if (max_steps >= 4096) throw std::invalid_argument("optimum search: max_episode_steps must be < 4096");
  IntersectionOptimum result;
  std::array<std::vector<Candidate>, kIntersectionVehicles> cands;
  std::array<std::vector<int>, kIntersectionVehicles> ids;
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    cands[i] = vehicle_candidates(start, i, options);
    if (cands[i].empty() || cands[i].size() >= 65536) {
      throw std::invalid_argument("optimum search: no profile passes within the time limit, or too many");
    }
    ids[i] = prefix_ids(cands[i], max_steps);
  }
  const auto k_count = static_cast<std::size_t>(max_steps) + 1;
  // Pairwise collision records: vehicles a and b collided at step k with these k-action prefixes. Their
  // motion does not depend on the third vehicle, so every plan sharing the two prefixes collides too (at
  // step k or earlier).
  std::unordered_set<std::uint64_t> collisions;
  std::array<std::vector<int>, kIntersectionVehicles> collision_ks;  // distinct k per pair, sorted
  constexpr std::array<std::array<std::size_t, 2>, kIntersectionVehicles> kPairs = {{{0, 1}, {0, 2}, {1, 2}}};
  auto key = [&](std::size_t pair, int k, std::size_t pa, std::size_t pb) {
    const auto ku = static_cast<std::size_t>(k);
    const std::size_t va = kPairs[pair][0], vb = kPairs[pair][1];
    return static_cast<std::uint64_t>(pair) | static_cast<std::uint64_t>(k) << 2 |
           static_cast<std::uint64_t>(ids[va][pa * k_count + ku]) << 14 |
           static_cast<std::uint64_t>(ids[vb][pb * k_count + ku]) << 30;
  };
  auto pair_collides = [&](std::size_t pair, std::size_t pa, std::size_t pb) {
    for (const int k : collision_ks[pair]) {
      if (collisions.contains(key(pair, k, pa, pb))) return true;
    }
    return false;
  };
  result.best_colliding_return = -std::numeric_limits<double>::infinity();

  // Simulates a plan not pruned; returns true when it is collision-free (then it is the level's, and
  // the class's, optimum).
  auto visit = [&](const std::array<std::size_t, kIntersectionVehicles>& p) {
    int collision_step = 0, steps = 0;
    bool success = false;
    IntersectionInfo info;
    const double ret = simulate(start, {&cands[0][p[0]], &cands[1][p[1]], &cands[2][p[2]]}, collision_step,
                                success, steps, info);
    ++result.plans_simulated;
    if (collision_step > 0) {
      const auto va = static_cast<std::size_t>(info.collided_a),
                 vb = static_cast<std::size_t>(info.collided_b);
      const std::size_t pair = va == 0 ? vb - 1 : 2;  // (0, 1) -> 0, (0, 2) -> 1, (1, 2) -> 2
      collisions.insert(key(pair, collision_step, p[va], p[vb]));
      auto& ks = collision_ks[pair];
      const auto it = std::lower_bound(ks.begin(), ks.end(), collision_step);
      if (it == ks.end() || *it != collision_step) ks.insert(it, collision_step);
      result.best_colliding_return = std::max(result.best_colliding_return, ret);
      return false;
    }
    if (!success) return false;  // cut by the time limit (not reached with exit steps <= the limit)
    result.collision_free = true;
    result.best_return = ret;
    result.best_steps = steps;
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) result.best_plan[i] = cands[i][p[i]].profile;
    return true;
  };

  // The all-full-throttle plan: profile 0 of every vehicle (the earliest exit, no delay).
  {
    int collision_step = 0, steps = 0;
    bool success = false;
    IntersectionInfo info;
    result.full_throttle_return =
        simulate(start, {&cands[0][0], &cands[1][0], &cands[2][0]}, collision_step, success, steps, info);
    result.full_throttle_collides = collision_step > 0;
    ++result.plans_simulated;
    ++result.plans_visited;
    if (collision_step == 0 && success) {  // every vehicle at its earliest exit: the optimum
      result.collision_free = true;
      result.best_return = result.full_throttle_return;
      result.best_steps = steps;
      for (std::size_t i = 0; i < kIntersectionVehicles; ++i) result.best_plan[i] = cands[i][0].profile;
      return result;
    }
  }

  // Levels T (the last exit step) in increasing order.
  std::vector<int> levels;
  int t0 = 0;
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    t0 = std::max(t0, cands[i].front().profile.exit_step);
    for (const auto& c : cands[i]) levels.push_back(c.profile.exit_step);
  }
  std::sort(levels.begin(), levels.end());
  levels.erase(std::unique(levels.begin(), levels.end()), levels.end());
  for (const int level : levels) {
    if (level < t0) continue;
    std::array<std::size_t, kIntersectionVehicles> lt{}, le{};  // counts with exit < level, <= level
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
      for (const auto& c : cands[i]) {
        lt[i] += c.profile.exit_step < level ? 1 : 0;
        le[i] += c.profile.exit_step <= level ? 1 : 0;
      }
    }
    // Plans of this level: the first vehicle j at the level's exit step, those before it earlier, those
    // after it at most at the level.
    for (std::size_t j = 0; j < kIntersectionVehicles; ++j) {
      std::array<std::size_t, kIntersectionVehicles> lo{}, hi{};
      for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
        lo[i] = i == j ? lt[i] : 0;
        hi[i] = i < j ? lt[i] : le[i];
      }
      std::array<std::size_t, kIntersectionVehicles> p{};
      for (p[0] = lo[0]; p[0] < hi[0]; ++p[0]) {
        for (p[1] = lo[1]; p[1] < hi[1]; ++p[1]) {
          ++result.plans_visited;  // counts pairs (1, 2) and whole plans
          if (pair_collides(0, p[0], p[1])) continue;
          for (p[2] = lo[2]; p[2] < hi[2]; ++p[2]) {
            ++result.plans_visited;
            if (pair_collides(1, p[0], p[2]) || pair_collides(2, p[1], p[2])) continue;
            if (visit(p)) return result;
            if (result.plans_simulated >= options.max_plans) {
              result.exhausted = false;
              return result;
            }
          }
        }
      }
    }
  }
  return result;
}

}  // namespace

double run_intersection_plan(IntersectionEnv& env,
                             const std::array<VehicleProfile, kIntersectionVehicles>& plan, bool* collided) {
  if (env.config().action_repeat != 1)
    throw std::invalid_argument("run_intersection_plan: plans are per control period (env action_repeat 1)");
  const double lim = env.config().accel_limit_mps2;
  const double ret = roll_out_plan(
      env, [&](std::size_t i, std::size_t t) { return profile_action(plan[i], static_cast<int>(t), lim); });
  if (collided != nullptr) *collided = env.info().collision;
  return ret;
}

IntersectionOptimum search_intersection_optimum(const IntersectionSetup& setup, std::uint64_t reset_seed,
                                                const OptimumSearchOptions& options) {
  IntersectionEnv env = control_period_env(setup);
  std::array<double, kIntersectionMaxObservation> obs_buffer{};
  const std::span<double> obs(obs_buffer.data(), env.spec().observation_dim());
  env.reset(reset_seed, obs);
  return search_from(env, options);
}

IntersectionOptimum search_intersection_optimum(
    const IntersectionSetup& setup, const std::array<double, kIntersectionVehicles>& distance_to_middle_m,
    const std::array<double, kIntersectionVehicles>& speed_mps, const OptimumSearchOptions& options) {
  IntersectionEnv env = control_period_env(setup);
  env.reset_to(distance_to_middle_m, speed_mps, {});
  return search_from(env, options);
}

IntersectionOptimumSummary estimate_intersection_optimum(const IntersectionSetup& setup, int episodes,
                                                         std::uint64_t seed,
                                                         const OptimumSearchOptions& options) {
  const auto t_start = std::chrono::steady_clock::now();
  IntersectionOptimumSummary sum;
  Rng seeds(seed);
  double feasible_return = 0.0, all_return = 0.0, throttle_return = 0.0;
  long throttle_collisions = 0;
  for (int k = 0; k < episodes; ++k) {
    IntersectionOptimum opt = search_intersection_optimum(setup, seeds.next_u64(), options);
    ++sum.episodes;
    sum.plans_simulated += opt.plans_simulated;
    sum.cut_starts += opt.exhausted ? 0 : 1;
    throttle_return += opt.full_throttle_return;
    throttle_collisions += opt.full_throttle_collides ? 1 : 0;
    if (opt.collision_free) {
      ++sum.collision_free_starts;
      feasible_return += opt.best_return;
      all_return += opt.best_return;
    } else {
      all_return += opt.best_colliding_return;
    }
    sum.per_start.push_back(opt);
  }
  if (sum.episodes > 0) {
    const double n = sum.episodes;
    sum.mean_optimal_return =
        sum.collision_free_starts > 0 ? feasible_return / sum.collision_free_starts : 0.0;
    sum.mean_return_all = all_return / n;
    sum.no_collision_free_share = (n - sum.collision_free_starts) / n;
    sum.mean_full_throttle_return = throttle_return / n;
    sum.full_throttle_collision_share = static_cast<double>(throttle_collisions) / n;
  }
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return sum;
}

}  // namespace kerb::studies
