// Tests of the intersection evaluation (intersection_evaluation.hpp): at constant speed a substantial
// share of the seeded starts collide, the rule-based baseline rarely and with a better return (the
// figures of assets/intersections/README.md).
#include "kerb/studies/intersection_evaluation.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <span>

#include "kerb/sim/config.hpp"

namespace kerb::studies {
namespace {

using sim::IntersectionBaseline;
using sim::IntersectionSetup;
using sim::IntersectionState;

IntersectionSetup shipped() {
  sim::Config config;
  return sim::load_intersection(config);  // every default: the shipped layout and settings
}

TEST(IntersectionBaseline, ConstantSpeedCollidesOftenTheBaselineRarely) {
  const auto setup = shipped();
  constexpr int kEpisodes = 1000;  // the figures of assets/intersections/README.md
  const double constant_share = constant_speed_collision_share(setup, kEpisodes, 1);
  EXPECT_GE(constant_share, 0.30);  // by design: a substantial share of starts are conflicts
  const IntersectionBaseline baseline(setup);
  const auto ev = evaluate_intersection(
      setup, [&](std::span<const double>, const IntersectionState& s) { return baseline.accelerations(s); },
      kEpisodes, 1);
  EXPECT_EQ(ev.episodes, kEpisodes);
  const double baseline_share = static_cast<double>(ev.collisions) / kEpisodes;
  EXPECT_LE(baseline_share, 0.02) << "constant speed: " << constant_share;
  EXPECT_LE(baseline_share, constant_share / 10.0);
  EXPECT_EQ(ev.successes + ev.collisions + ev.timeouts, kEpisodes);
  EXPECT_GE(ev.successes, kEpisodes - ev.collisions - ev.timeouts);
  EXPECT_EQ(ev.timeouts, 0);
  EXPECT_NEAR(ev.mean_risk_per_episode, 50.0 * baseline_share, 1e-9);
  // It drives, not only avoids: it beats constant speed on return.
  const auto constant = evaluate_intersection(
      setup, [](std::span<const double>, const IntersectionState&) { return std::array<double, 3>{}; },
      kEpisodes, 1);
  EXPECT_GT(ev.mean_return, constant.mean_return);
  std::printf(
      "  %d seeded starts (seed 1): constant speed collides in %.1f%% (return %.2f); baseline: return %.2f "
      "+- %.2f, %ld collisions, %ld successes, %ld time-outs, %.1f steps per episode\n",
      kEpisodes, 100.0 * constant_share, constant.mean_return, ev.mean_return, ev.std_return, ev.collisions,
      ev.successes, ev.timeouts, ev.mean_episode_steps);
}

}  // namespace
}  // namespace kerb::studies
