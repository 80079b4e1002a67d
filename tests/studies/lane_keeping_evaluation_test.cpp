// Tests of the lane-keeping evaluation (lane_keeping_evaluation.hpp): the baseline controller keeps the
// shipped loop, on the bicycle model and on the Bullet car with either tyre model.
#include "kerb/studies/lane_keeping_evaluation.hpp"

#include <gtest/gtest.h>

#include "kerb/sim/config.hpp"

namespace kerb::studies {
namespace {

using sim::LaneKeepingBaseline;
using sim::LaneKeepingEnv;
using sim::LaneKeepingSetup;
using sim::TyreModel;

LaneKeepingSetup shipped() {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  return sim::load_lane_keeping(config);
}

LaneKeepingSetup shipped_bullet(TyreModel tyres) {
  LaneKeepingSetup setup = shipped();
  setup.env.dynamics = sim::Dynamics::kBullet;
  setup.env.bullet.tyres = tyres;
  return setup;
}

TEST(LaneKeepingEnv, BulletDynamicsKeepTheInterfaceAndTheBaselineKeepsTheLane) {
  for (const TyreModel tyres : {TyreModel::kSlip, TyreModel::kStock}) {
    const LaneKeepingSetup setup = shipped_bullet(tyres);
    const LaneKeepingEnv env(setup);
    ASSERT_NE(env.bullet(), nullptr);
    EXPECT_EQ(env.spec().observation_names, LaneKeepingEnv(shipped()).spec().observation_names);
    EXPECT_EQ(env.spec().action_high, LaneKeepingEnv(shipped()).spec().action_high);
    const LaneKeepingBaseline baseline;
    const auto ev = evaluate_lane_keeping(
        setup, [&](double d, double e) { return baseline.steer_rad(d, e); }, 4, 1);
    EXPECT_EQ(ev.departures, 0) << static_cast<int>(tyres);
    EXPECT_LT(ev.mean_abs_lateral_m, 0.04) << static_cast<int>(tyres);
  }
  EXPECT_EQ(LaneKeepingEnv(shipped()).bullet(), nullptr);
}

TEST(LaneKeepingBaseline, KeepsTheShippedLoopWithoutDepartures) {
  const auto setup = shipped();
  const LaneKeepingBaseline baseline;
  const auto ev = evaluate_lane_keeping(
      setup, [&](double d, double e) { return baseline.steer_rad(d, e); }, 8, 1);
  EXPECT_EQ(ev.episodes, 8);
  EXPECT_EQ(ev.departures, 0);
  EXPECT_LT(ev.mean_abs_lateral_m, 0.02);
  EXPECT_GT(ev.mean_return, -5.0);
  // Its steer limit keeps steady cornering under 0.4 g; what remains are the peaks of a_y right after
  // a steer change (linear tyres build force at once), mostly just after the random starts.
  EXPECT_LT(ev.beyond_linear_tyres_fraction, 0.02);
}

}  // namespace
}  // namespace kerb::studies
