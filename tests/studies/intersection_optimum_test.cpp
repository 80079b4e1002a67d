// Tests of the intersection optimum search (intersection_optimum.hpp): hand-computed optima of scripted
// starts, a start in which one vehicle must yield, the comparison with the rule-based baseline, the
// replay of the chosen plan, determinism, and (printed) the expectation over seeded starts and the gap
// to a finer plan class.
#include "kerb/studies/intersection_optimum.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <string>

#include "kerb/sim/rng.hpp"

namespace kerb::studies {
namespace {

using sim::Config;
using sim::IntersectionBaseline;
using sim::IntersectionEnv;
using sim::IntersectionSetup;
using sim::Rng;
using sim::StepResult;

IntersectionSetup shipped() {
  Config config;
  return sim::load_intersection(config);  // every default: the shipped layout and settings
}

// The task at the paper's settings: decisions every control period, as the optimum and the planner take them.
IntersectionSetup preset() {
  Config config = Config::load(sim::assets_dir() + "/presets/intersection_paper.toml");
  return sim::load_intersection(config);
}

/// The step (0.1 s each) in which a lone vehicle at full throttle (+3 m/s^2 up to 14 m/s) passes an exit
/// d metres ahead from speed v, by hand: the first step whose end lies beyond the exit.
int full_throttle_exit_step(double d, double v) {
  const double t_ramp = (14.0 - v) / 3.0, d_ramp = (14.0 * 14.0 - v * v) / 6.0;
  const double t = d <= d_ramp ? (-v + std::sqrt(v * v + 6.0 * d)) / 3.0 : t_ramp + (d - d_ramp) / 14.0;
  return static_cast<int>(std::floor(t / 0.1)) + 1;
}

/// The baseline's return from the start reset_seed draws.
double baseline_return(const IntersectionSetup& setup, const IntersectionBaseline& baseline,
                       std::uint64_t reset_seed, bool& collided) {
  IntersectionEnv env(setup);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset(reset_seed, obs);
  double ret = 0.0;
  for (;;) {
    const auto a = baseline.accelerations(env.state());
    const StepResult r = env.step(a, obs, risk);
    ret += r.reward;
    if (r.terminated || r.truncated) break;
  }
  collided = env.info().collision;
  return ret;
}

double best_of(const IntersectionOptimum& o) {
  return o.collision_free ? o.best_return : o.best_colliding_return;
}

TEST(IntersectionOptimum, FarApartInTimeTheOptimumIsFullThrottle) {
  // Vehicle 1 (20 m before the middle, 14 m/s) clears both its zones (path 1: [58.4, 65.1] with vehicle
  // 2, [54.5, 62.5] with vehicle 3) by 1.8 s; vehicle 2 (35 m, 14 m/s) enters its zone with vehicle 1
  // at 2.14 s and leaves the one with vehicle 3 at 2.9 s; vehicle 3 (50 m, 6 m/s) enters its first zone
  // at 3.9 s. Nobody needs to yield: the optimum is full throttle, the last to pass is vehicle 3.
  const auto setup = shipped();
  const auto opt = search_intersection_optimum(setup, {20.0, 35.0, 50.0}, {14.0, 14.0, 6.0});
  ASSERT_TRUE(opt.collision_free);
  EXPECT_FALSE(opt.full_throttle_collides);
  const double exit3 = 5.25 * std::numbers::pi / 4.0 + 6.5;  // exit - middle: half the arc + 6.5 m
  const int t3 = full_throttle_exit_step(50.0 + exit3, 6.0);
  EXPECT_EQ(t3, 51);
  EXPECT_GT(t3, full_throttle_exit_step(30.0, 14.0));
  EXPECT_GT(t3, full_throttle_exit_step(45.0, 14.0));
  EXPECT_DOUBLE_EQ(opt.best_return, 40.0 - t3);  // 3 passes, success, -1 per step
  EXPECT_DOUBLE_EQ(opt.full_throttle_return, opt.best_return);
  EXPECT_EQ(opt.best_steps, t3);
  for (const auto& p : opt.best_plan) {
    EXPECT_EQ(p.brake_steps, 0);
    EXPECT_EQ(p.hold_steps, 0);
  }
  EXPECT_EQ(opt.plans_simulated, 1);
}

TEST(IntersectionOptimum, WhenFullThrottleCollidesOneVehicleYields) {
  // Vehicles 1 and 2 both 25 m before the middle at 14 m/s reach their common zone together; vehicle 3
  // is far behind (50 m, 6 m/s) and passes last at full throttle in step 51 whatever the others do (see
  // FarApartInTimeTheOptimumIsFullThrottle). Full throttle collides; braking one of the two avoids it,
  // and here for free: the optimum is the bound 40 - 51 of every vehicle at its earliest exit.
  const auto setup = shipped();
  const auto opt = search_intersection_optimum(setup, {25.0, 25.0, 50.0}, {14.0, 14.0, 6.0});
  EXPECT_TRUE(opt.full_throttle_collides);
  ASSERT_TRUE(opt.collision_free);
  EXPECT_TRUE(opt.exhausted);
  EXPECT_DOUBLE_EQ(opt.best_return, 40.0 - 51);
  EXPECT_GT(opt.best_plan[0].brake_steps + opt.best_plan[1].brake_steps, 0);  // one of the two yields
  EXPECT_GT(opt.best_return, opt.full_throttle_return);
  // The chosen plan replayed through a fresh environment gives the same return, collision-free.
  IntersectionEnv env(setup);
  env.reset_to({25.0, 25.0, 50.0}, {14.0, 14.0, 6.0}, {});
  bool collided = true;
  EXPECT_DOUBLE_EQ(run_intersection_plan(env, opt.best_plan, &collided), opt.best_return);
  EXPECT_FALSE(collided);
  std::printf("  yield: best return %.0f (plan b = %d, %d, %d), full throttle %.0f (collides), %ld plans\n",
              opt.best_return, opt.best_plan[0].brake_steps, opt.best_plan[1].brake_steps,
              opt.best_plan[2].brake_steps, opt.full_throttle_return, opt.plans_simulated);
}

TEST(IntersectionOptimum, WhenTheYielderIsTheLastToPassYieldingCosts) {
  // Vehicle 3 (20 m, 14 m/s) is out by step 22 and clear of the others' zones by 1.8 s; vehicles 1 and 2
  // (45 m, 14 m/s) meet in their common zone at 3.0 s. At full throttle both would pass in step 40 (return
  // 40 - 40 = 0), but they collide: the yielder passes later, and the optimum is below 0.
  const auto setup = shipped();
  EXPECT_EQ(full_throttle_exit_step(55.0, 14.0), 40);
  const auto opt = search_intersection_optimum(setup, {45.0, 45.0, 20.0}, {14.0, 14.0, 14.0});
  EXPECT_TRUE(opt.full_throttle_collides);
  ASSERT_TRUE(opt.collision_free);
  EXPECT_LT(opt.best_return, 0.0);
  EXPECT_GT(opt.best_return, -10.0);  // a yield of well under a second
  EXPECT_GT(opt.best_plan[0].brake_steps + opt.best_plan[1].brake_steps, 0);
  EXPECT_EQ(opt.best_plan[2].brake_steps, 0);
  std::printf("  costly yield: best return %.0f (b = %d, %d, %d), %ld plans simulated\n", opt.best_return,
              opt.best_plan[0].brake_steps, opt.best_plan[1].brake_steps, opt.best_plan[2].brake_steps,
              opt.plans_simulated);
}

TEST(IntersectionOptimum, SeededStartIsTheEnvironmentsAndTheSearchIsDeterministic) {
  const auto setup = shipped();
  Rng seeds(1);
  for (int k = 0; k < 5; ++k) {
    const std::uint64_t s = seeds.next_u64();
    const auto a = search_intersection_optimum(setup, s);
    const auto b = search_intersection_optimum(setup, s);
    EXPECT_EQ(a.collision_free, b.collision_free);
    EXPECT_EQ(a.best_return, b.best_return);
    EXPECT_EQ(a.plans_simulated, b.plans_simulated);
    for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(a.best_plan[i].brake_steps, b.best_plan[i].brake_steps);
    if (!a.collision_free) continue;
    IntersectionEnv env(setup);
    std::array<double, 6> obs{};
    env.reset(s, obs);  // the same start as the search's
    bool collided = true;
    EXPECT_DOUBLE_EQ(run_intersection_plan(env, a.best_plan, &collided), a.best_return);
    EXPECT_FALSE(collided);
  }
}

// The optimum is the task's, per control period, whatever action repeat a policy is trained with.
TEST(IntersectionOptimum, IgnoresTheActionRepeatOfPolicies) {
  const auto setup = shipped();
  auto held = setup;
  held.env.action_repeat = 5;
  Rng seeds(3);
  for (int k = 0; k < 3; ++k) {
    const std::uint64_t s = seeds.next_u64();
    const auto a = search_intersection_optimum(setup, s);
    const auto b = search_intersection_optimum(held, s);
    EXPECT_EQ(a.collision_free, b.collision_free);
    EXPECT_EQ(a.best_return, b.best_return);
    EXPECT_EQ(a.plans_simulated, b.plans_simulated);
  }
  IntersectionEnv env(held);
  const std::array<VehicleProfile, 3> plan{};
  EXPECT_THROW(run_intersection_plan(env, plan), std::invalid_argument);
}

TEST(IntersectionOptimum, NeverBelowTheBaselineOnTwoHundredStarts) {
  // The baseline is a feasible closed-loop controller; the open-loop class must not lose to it.
  const auto setup = shipped();
  const IntersectionBaseline baseline(setup);
  constexpr int kStarts = 200;
  const auto sum = estimate_intersection_optimum(setup, kStarts, 1);
  Rng seeds(1);
  int below = 0, baseline_collisions = 0;
  double baseline_sum = 0.0;
  for (int k = 0; k < kStarts; ++k) {
    bool collided = false;
    const double b = baseline_return(setup, baseline, seeds.next_u64(), collided);
    baseline_collisions += collided ? 1 : 0;
    baseline_sum += b;
    const auto& o = sum.per_start[static_cast<std::size_t>(k)];
    if (best_of(o) < b) ++below;
    EXPECT_GE(best_of(o), b) << "start " << k;
    EXPECT_TRUE(o.exhausted) << "start " << k;
    if (!collided) {
      EXPECT_TRUE(o.collision_free) << "start " << k;  // the baseline shows one exists
    }
  }
  EXPECT_EQ(below, 0);
  std::printf(
      "  %d starts (seed 1): optimum %.3f over %d collision-free starts (%.3f over all), baseline %.3f "
      "(%d collisions), full throttle %.3f; %d starts below the baseline; %ld plans, %.2f s\n",
      kStarts, sum.mean_optimal_return, sum.collision_free_starts, sum.mean_return_all,
      baseline_sum / kStarts, baseline_collisions, sum.mean_full_throttle_return, below, sum.plans_simulated,
      sum.seconds);
}

/// The expectation over seeded starts of the preset, and the gap to a finer class on a subset.
void print_expectation(int episodes, int finer_episodes) {
  const auto setup = preset();
  const auto sum = estimate_intersection_optimum(setup, episodes, 1);
  std::printf(
      "  %d seeded starts (seed 1), preset: expected optimal return %.3f over the %d starts with a "
      "collision-free plan, %.3f over all; no collision-free plan in %.1f%% (an upper bound on the "
      "unavoidable share); full throttle %.3f (collides in %.1f%%); %ld plans simulated, %d searches cut; "
      "%.2f s\n",
      episodes, sum.mean_optimal_return, sum.collision_free_starts, sum.mean_return_all,
      100.0 * sum.no_collision_free_share, sum.mean_full_throttle_return,
      100.0 * sum.full_throttle_collision_share, sum.plans_simulated, sum.cut_starts, sum.seconds);
  const IntersectionBaseline baseline(setup);
  Rng seeds(1);
  int below = 0;
  double baseline_sum = 0.0;
  for (int k = 0; k < episodes; ++k) {
    bool collided = false;
    const double b = baseline_return(setup, baseline, seeds.next_u64(), collided);
    baseline_sum += b;
    below += best_of(sum.per_start[static_cast<std::size_t>(k)]) < b ? 1 : 0;
  }
  EXPECT_EQ(below, 0);
  std::printf("  baseline on the same starts: %.3f; the optimum is below it on %d starts\n",
              baseline_sum / episodes, below);
  int longest_brake = 0;
  for (const auto& o : sum.per_start) {
    for (const auto& p : o.best_plan) longest_brake = std::max(longest_brake, p.brake_steps);
  }
  std::printf("  longest brake phase of an optimal plan: %d steps (the class allows %d)\n", longest_brake,
              OptimumSearchOptions{}.max_brake_steps);
  // The starts without a collision-free plan, again with a much finer class.
  OptimumSearchOptions widest;
  widest.max_brake_steps = 100;
  widest.brake_levels_mps2 = {3.0, 2.0, 1.0, 0.5};
  widest.hold_steps = {2, 5, 10, 20};
  Rng again(1);
  for (int k = 0; k < episodes; ++k) {
    const std::uint64_t reset_seed = again.next_u64();
    const auto& o = sum.per_start[static_cast<std::size_t>(k)];
    if (o.collision_free) continue;
    const auto w = search_intersection_optimum(setup, reset_seed, widest);
    bool collided = false;
    const double b = baseline_return(setup, baseline, reset_seed, collided);
    IntersectionEnv env(setup);
    std::array<double, 6> obs{};
    env.reset(reset_seed, obs);
    std::printf("  start %d: l = %.2f, %.2f, %.2f m, v = %.2f, %.2f, %.2f m/s\n", k,
                env.distance_to_middle_m(0), env.distance_to_middle_m(1), env.distance_to_middle_m(2),
                env.state().speed_mps[0], env.state().speed_mps[1], env.state().speed_mps[2]);
    std::printf(
        "  start %d without a collision-free plan: best colliding return %.0f; widest class (brake "
        "-3/-2/-1/-0.5, "
        "hold 0/2/5/10/20, b <= 100): %s (%ld plans, searched %s); the baseline %s (return %.0f)\n",
        k, o.best_colliding_return, w.collision_free ? "collision-free" : "still none", w.plans_simulated,
        w.exhausted ? "fully" : "partly", collided ? "collides too" : "does not collide", b);
  }
  OptimumSearchOptions finer;
  finer.brake_levels_mps2 = {3.0, 1.5};
  finer.hold_steps = {5, 10, 20};
  const auto fine = estimate_intersection_optimum(setup, finer_episodes, 1, finer);
  double gap = 0.0, max_gap = 0.0;
  int improved = 0, newly_feasible = 0;
  for (int k = 0; k < finer_episodes; ++k) {
    const auto& c = sum.per_start[static_cast<std::size_t>(k)];
    const auto& f = fine.per_start[static_cast<std::size_t>(k)];
    EXPECT_GE(best_of(f), best_of(c)) << "start " << k;  // a superset of plans
    if (f.collision_free && !c.collision_free) ++newly_feasible;
    const double d = best_of(f) - best_of(c);
    gap += d;
    max_gap = std::max(max_gap, d);
    improved += d > 0.0 ? 1 : 0;
  }
  std::printf(
      "  finer class (brake -3 or -1.5 m/s^2, hold 0/5/10/20 steps) on the first %d starts: mean gain %.3f, "
      "largest %.0f, %d starts improved, %d newly collision-free; %.2f s\n",
      finer_episodes, gap / finer_episodes, max_gap, improved, newly_feasible, fine.seconds);
}

TEST(IntersectionOptimum, PrintsTheExpectationOnFewStarts) {
  print_expectation(50, 2);
}

// The figures of intersection_optimum.hpp and docs/tasks.md: 1000 starts (run with
// --gtest_also_run_disabled_tests).
TEST(IntersectionOptimum, DISABLED_ExpectationOverOneThousandStarts) {
  print_expectation(1000, 200);
}

}  // namespace
}  // namespace kerb::studies
