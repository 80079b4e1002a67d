#include "kerb/sim/lane_keeping.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "support/alloc_counter.hpp"

namespace kerb::sim {
namespace {

constexpr double kRadius = 100.0;
constexpr double kPi = std::numbers::pi;

// A counter-clockwise circle road of radius 100 m centred at the origin, starting at (R, 0).
std::shared_ptr<const Road> circle_road() {
  std::vector<SurveyPoint> pts;
  for (int i = 0; i < 400; ++i) {
    const double a = 2 * kPi * i / 400;
    pts.push_back({kRadius * std::cos(a), kRadius * std::sin(a)});
  }
  return std::make_shared<const Road>(Road::from_points(pts, RoadOptions{}, "circle"));
}

LaneKeepingSetup shipped() {
  Config config = Config::load(assets_dir() + "/presets/lane_keeping.toml");
  LaneKeepingSetup setup = load_lane_keeping(config);
  EXPECT_EQ(config.get_string("task", ""), "lane_keeping");
  load_lane_keeping_baseline(config);
  // (That the preset has no unknown key at all is checked by the CLI test: kerb eval reads every
  // section, the training ones included, which kerb_sim does not know.)
  return setup;
}

TEST(LaneKeepingEnv, SpecIsThePapers) {
  const LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  EXPECT_EQ(env.spec().observation_dim(), 2u);
  EXPECT_EQ(env.spec().action_dim(), 1u);
  EXPECT_EQ(env.spec().risk_dim(), 1u);
  EXPECT_DOUBLE_EQ(env.spec().action_high[0], kPi / 4);
  EXPECT_DOUBLE_EQ(env.spec().action_low[0], -kPi / 4);
}

TEST(LaneKeepingEnv, RewardIsThePapersAtAStateComputedByHand) {
  // Start 0.5 m left of the centre (inside the CCW circle) at s = 0, aligned with the road, no
  // lateral motion; with zero steer the car drives straight 50/3.6 * 0.1 m along +y from (99.5, 0).
  LaneKeepingConfig config;
  config.steady_cornering_start = false;
  LaneKeepingEnv env(circle_road(), VehicleParams{}, config);
  double obs[2], risk[1];
  env.reset_to(0.0, 0.5, 0.0, obs);
  EXPECT_NEAR(obs[0], 0.5, 1e-6);
  EXPECT_NEAR(obs[1], 0.0, 1e-6);
  const double zero = 0.0;
  const StepResult r = env.step({&zero, 1}, obs, risk);
  const double travelled = 50.0 / 3.6 * 0.1;
  const double d = kRadius - std::hypot(kRadius - 0.5, travelled);
  const double e = -std::atan2(travelled, kRadius - 0.5);  // the road turned left under a straight car
  EXPECT_NEAR(obs[0], d, 1e-6);
  EXPECT_NEAR(obs[1], e, 1e-6);
  EXPECT_NEAR(r.reward, -(100.0 / 9.0) * d * d - e * e, 1e-6);
  EXPECT_EQ(risk[0], 0.0);
  EXPECT_FALSE(r.terminated);
  EXPECT_FALSE(r.truncated);
  EXPECT_EQ(r.status, StepStatus::kOk);
}

TEST(LaneKeepingEnv, DepartureGivesRiskAndRecoversByDefault) {
  LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[2], risk[1];
  env.reset_to(10.0, -1.45, -0.1, obs);  // right of centre, heading further right
  const double zero = 0.0;
  const StepResult r = env.step({&zero, 1}, obs, risk);
  EXPECT_EQ(risk[0], 100.0);
  EXPECT_TRUE(env.info().departed);
  EXPECT_LT(env.info().lateral_m, -1.5);
  EXPECT_FALSE(r.terminated);
  EXPECT_LT(env.info().projection.lateral_m, -1.5);  // info describes the departure, not the recovery
  // the reward is that of the departure state
  const double d = env.info().lateral_m, e = env.info().heading_error_rad;
  EXPECT_NEAR(r.reward, -(100.0 / 9.0) * d * d - e * e, 1e-12);
  // ... and the car is back on the centre line, aligned
  EXPECT_NEAR(obs[0], 0.0, 1e-6);
  EXPECT_NEAR(obs[1], 0.0, 1e-6);
  EXPECT_NEAR(env.state().yaw_rate_rps, 50.0 / 3.6 / kRadius, 1e-6);  // cornering with the road
  // the next step is an ordinary one
  env.step({&zero, 1}, obs, risk);
  EXPECT_EQ(risk[0], 0.0);
}

// With env.validity_risk the risk gains a second entry, "lateral_acceleration": validity_risk on every
// step whose peak |a_y| exceeds the linear-tyre limit, 0 otherwise; its buffer must then hold two.
TEST(LaneKeepingEnv, ValidityRiskCountsStepsBeyondTheLinearTyres) {
  LaneKeepingConfig config;
  config.validity_risk = 2.5;
  LaneKeepingEnv env(circle_road(), VehicleParams{}, config);
  ASSERT_EQ(env.spec().risk_dim(), 2u);
  EXPECT_EQ(env.spec().risk_names[1], "lateral_acceleration");
  double obs[2], risk[2];
  env.reset_to(10.0, 0.0, 0.0, obs);
  int beyond = 0, within = 0;
  for (const double steer : {0.0, 0.3, -0.3, 0.01, 0.6}) {
    env.step({&steer, 1}, obs, risk);
    const bool over = std::abs(env.info().lateral_accel_mps2) > 0.4 * kGravity_mps2;
    EXPECT_EQ(env.info().beyond_linear_tyres, over);
    EXPECT_EQ(risk[1], over ? 2.5 : 0.0) << steer;
    (over ? beyond : within) += 1;
  }
  EXPECT_GE(beyond, 1);
  EXPECT_GE(within, 1);
  double one[1];
  const double zero = 0.0;
  EXPECT_EQ(env.step({&zero, 1}, obs, one).status, StepStatus::kBadBufferSize);
  // Off by default: one risk, whatever the lateral acceleration.
  EXPECT_EQ(LaneKeepingEnv(circle_road(), VehicleParams{}, LaneKeepingConfig{}).spec().risk_dim(), 1u);
}

TEST(LaneKeepingEnv, DepartureTerminatesWhenConfigured) {
  LaneKeepingConfig config;
  config.after_departure = AfterDeparture::kTerminate;
  LaneKeepingEnv env(circle_road(), VehicleParams{}, config);
  double obs[2], risk[1];
  env.reset_to(10.0, 1.45, 0.1, obs);  // left of centre, heading further left
  const double zero = 0.0;
  const StepResult r = env.step({&zero, 1}, obs, risk);
  EXPECT_EQ(risk[0], 100.0);
  EXPECT_TRUE(r.terminated);
  EXPECT_FALSE(r.truncated);
  EXPECT_GT(obs[0], 1.5);  // the final observation, for the caller
}

TEST(LaneKeepingEnv, BodyRuleCountsTheCarsWidth) {
  LaneKeepingConfig config;
  config.departure_rule = DepartureRule::kBody;
  LaneKeepingEnv body(circle_road(), VehicleParams{}, config);
  LaneKeepingEnv centre(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[2], risk_body[1], risk_centre[1];
  const double zero = 0.0;
  body.reset_to(10.0, -0.7, 0.0, obs);  // |d| + 0.9 m half width > 1.5 m
  body.step({&zero, 1}, obs, risk_body);
  centre.reset_to(10.0, -0.7, 0.0, obs);
  centre.step({&zero, 1}, obs, risk_centre);
  EXPECT_EQ(risk_body[0], 100.0);
  EXPECT_EQ(risk_centre[0], 0.0);
}

TEST(LaneKeepingEnv, TruncatesExactlyAtTheTimeLimit) {
  LaneKeepingConfig config;
  config.max_episode_steps = 7;
  LaneKeepingEnv env(circle_road(), VehicleParams{}, config);
  double obs[2], risk[1];
  env.reset(3, obs);
  const LaneKeepingBaseline baseline;
  for (int i = 1; i <= 7; ++i) {
    const double steer = baseline.steer_rad(obs[0], obs[1]);
    const StepResult r = env.step({&steer, 1}, obs, risk);
    EXPECT_EQ(r.truncated, i == 7) << i;
    EXPECT_FALSE(r.terminated);
  }
}

TEST(LaneKeepingEnv, ClipsTheActionToTheSteerLimit) {
  LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[2], risk[1];
  env.reset_to(0.0, 0.0, 0.0, obs);
  const double big = 10.0;
  env.step({&big, 1}, obs, risk);
  EXPECT_DOUBLE_EQ(env.info().steer_rad, kPi / 4);
}

TEST(LaneKeepingEnv, NonFiniteActionIsReportedAndNeverEntersTheState) {
  LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[2], risk[1] = {42.0};
  env.reset_to(5.0, 0.2, 0.01, obs);
  const BicycleState before = env.state();
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    const StepResult r = env.step({&bad, 1}, obs, risk);
    EXPECT_EQ(r.status, StepStatus::kInvalidAction);
    EXPECT_EQ(env.state().x_m, before.x_m);
    EXPECT_EQ(env.state().yaw_rate_rps, before.yaw_rate_rps);
    EXPECT_NEAR(obs[0], 0.2, 1e-6);
    EXPECT_EQ(risk[0], 0.0);
    EXPECT_EQ(env.info().episode_step, 0);
  }
}

TEST(LaneKeepingEnv, WrongBufferSizesAreReportedAndChangeNothing) {
  LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[3] = {7, 7, 7}, risk[2] = {7, 7};
  env.reset_to(5.0, 0.2, 0.0, std::span(obs, 2));
  const BicycleState before = env.state();
  const double a[2] = {0.0, 0.0};
  EXPECT_EQ(env.step(std::span(a, 2), std::span(obs, 2), std::span(risk, 1)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.step(std::span(a, 1), std::span(obs, 3), std::span(risk, 1)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.step(std::span(a, 1), std::span(obs, 2), std::span(risk, 0)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.state().x_m, before.x_m);
  EXPECT_EQ(env.info().episode_step, 0);
  EXPECT_EQ(risk[0], 7.0);
  EXPECT_THROW(env.reset(1, std::span(obs, 3)), std::invalid_argument);
}

TEST(LaneKeepingEnv, NonFiniteScriptedStartIsAnError) {
  LaneKeepingEnv env(circle_road(), VehicleParams{}, LaneKeepingConfig{});
  double obs[2];
  EXPECT_THROW(env.reset_to(std::nan(""), 0.0, 0.0, obs), std::invalid_argument);
  EXPECT_THROW(env.reset_to(1.0, std::numeric_limits<double>::infinity(), 0.0, obs), std::invalid_argument);
}

TEST(LaneKeepingEnv, StartsThatWouldAlreadyDepartAreRejected) {
  LaneKeepingConfig config;
  config.start_lateral_max_m = 1.5;
  EXPECT_THAT([&] { LaneKeepingEnv(circle_road(), VehicleParams{}, config); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("env.start_lateral_max_m")));
  config.start_lateral_max_m = 0.7;  // fine for the centre rule, not with the 0.9 m half body width
  EXPECT_NO_THROW(LaneKeepingEnv(circle_road(), VehicleParams{}, config));
  config.departure_rule = DepartureRule::kBody;
  EXPECT_THAT([&] { LaneKeepingEnv(circle_road(), VehicleParams{}, config); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("body rule")));
}

TEST(LaneKeepingEnv, SameSeedGivesTheIdenticalTrajectory) {
  const auto setup = shipped();
  auto run = [&](std::uint64_t seed) {
    LaneKeepingEnv env(setup);
    Rng actions(99);
    double obs[2], risk[1];
    env.reset(seed, obs);
    std::vector<double> trace;
    for (int i = 0; i < 300; ++i) {
      const double a = actions.uniform(-0.1, 0.1);
      const StepResult r = env.step({&a, 1}, obs, risk);
      trace.insert(trace.end(), {obs[0], obs[1], r.reward, risk[0], env.state().x_m});
      if (r.truncated || r.terminated) env.reset(seed + 1000, obs);
    }
    return trace;
  };
  EXPECT_EQ(run(5), run(5));  // bit for bit
  EXPECT_NE(run(5), run(6));
}

TEST(LaneKeepingEnv, StartsInTheLearnersOwnStretch) {
  auto setup = shipped();
  setup.env.start_stretch_count = 4;
  setup.env.start_stretch_index = 2;
  LaneKeepingEnv env(setup);
  double obs[2];
  const double length = setup.road->length_m();
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    env.reset(seed, obs);
    EXPECT_GE(env.info().projection.s_m, 0.5 * length - 1e-6);
    EXPECT_LT(env.info().projection.s_m, 0.75 * length + 1e-6);
    EXPECT_LE(std::abs(obs[0]), setup.env.start_lateral_max_m + 1e-9);
    EXPECT_LE(std::abs(obs[1]), setup.env.start_heading_max_rad + 1e-9);
  }
}

TEST(LaneKeepingEnv, StepProjectionAlwaysAgreesWithAGlobalSearch) {
  // The O(1) projection seeded by the predicted distance driven never loses the car, also across the
  // loop's seam, through recoveries and resets.
  const auto setup = shipped();
  LaneKeepingEnv env(setup);
  double obs[2], risk[1];
  env.reset(2, obs);
  Rng rng(4);
  int checked = 0;
  for (int i = 0; i < 3000; ++i) {
    const double a = rng.uniform(-0.2, 0.2);
    const StepResult r = env.step({&a, 1}, obs, risk);
    if (!env.info().departed) {
      const RoadProjection global = setup.road->project_global(env.state().x_m, env.state().y_m);
      EXPECT_NEAR(obs[0], global.lateral_m, 1e-9) << i;
      EXPECT_NEAR(std::remainder(env.info().projection.s_m - global.s_m, setup.road->length_m()), 0.0, 1e-9)
          << i;
      ++checked;
    }
    if (r.truncated || r.terminated) env.reset(static_cast<std::uint64_t>(100 + i), obs);
  }
  EXPECT_GT(checked, 2000);
}

// Random steps, with their departures, recoveries and resets, allocate nothing.
void expect_steps_do_not_allocate(LaneKeepingEnv& env, int steps) {
  double obs[2], risk[1];
  env.reset(1, obs);
  const double zero = 0.0;
  env.step({&zero, 1}, obs, risk);  // Bullet sizes its work arrays on the first step
  Rng rng(3);
  const test::AllocationGuard guard;
  for (int i = 0; i < steps; ++i) {
    const double a = rng.uniform(-0.3, 0.3);
    const StepResult r = env.step({&a, 1}, obs, risk);
    if (r.truncated || r.terminated) env.reset(static_cast<std::uint64_t>(i), obs);
  }
  EXPECT_EQ(guard.count(), 0u);
}

TEST(LaneKeepingEnv, StepDoesNotAllocate) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  LaneKeepingEnv env(shipped());
  expect_steps_do_not_allocate(env, 5000);
}

LaneKeepingSetup shipped_bullet(TyreModel tyres) {
  LaneKeepingSetup setup = shipped();
  setup.env.dynamics = Dynamics::kBullet;
  setup.env.bullet.tyres = tyres;
  return setup;
}

TEST(LaneKeepingEnv, BulletStartsWhereTheBicycleStartsAndReplaysExactly) {
  const LaneKeepingSetup setup = shipped_bullet(TyreModel::kSlip);
  LaneKeepingEnv bullet(setup), bicycle(shipped());
  double obs_bullet[2], obs_bicycle[2], risk[1];
  bullet.reset(7, obs_bullet);
  bicycle.reset(7, obs_bicycle);
  EXPECT_NEAR(obs_bullet[0], obs_bicycle[0], 1e-4);
  EXPECT_NEAR(obs_bullet[1], obs_bicycle[1], 1e-6);
  const auto run = [&](LaneKeepingEnv& env) {
    double obs[2];
    env.reset(11, obs);
    std::vector<double> trace;
    for (int k = 0; k < 60; ++k) {
      const double a = -0.4 * obs[0] - 3.0 * obs[1];
      const StepResult r = env.step({&a, 1}, obs, risk);
      trace.insert(trace.end(),
                   {obs[0], obs[1], r.reward, env.info().lateral_accel_mps2, env.info().speed_mps});
    }
    return trace;
  };
  const std::vector<double> first = run(bullet);
  EXPECT_EQ(run(bullet), first);
  LaneKeepingEnv other(setup);
  EXPECT_EQ(run(other), first);
  EXPECT_NEAR(bullet.info().speed_mps, 50.0 / 3.6, 0.05);
}

TEST(LaneKeepingEnv, BulletStepDoesNotAllocate) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  LaneKeepingEnv env(shipped_bullet(TyreModel::kSlip));
  expect_steps_do_not_allocate(env, 500);
}

TEST(VectorEnv, ResetsEndedEpisodesAndKeepsTheFinalObservation) {
  const auto setup = shipped();
  auto make = [&] {
    std::vector<std::unique_ptr<Env>> envs;
    for (int i = 0; i < 3; ++i) {
      auto config = setup.env;
      config.max_episode_steps = 5 + i;
      envs.push_back(std::make_unique<LaneKeepingEnv>(setup.road, setup.vehicle, config));
    }
    return VectorEnv(std::move(envs), 11);
  };
  VectorEnv batch = make();
  const double actions[3] = {0.01, -0.01, 0.0};
  std::vector<double> trace;
  for (int t = 1; t <= 6; ++t) {
    batch.step(actions);
    for (std::size_t i = 0; i < 3; ++i) {
      const bool ended = batch.results()[i].truncated;
      EXPECT_EQ(ended, t == 5 + static_cast<int>(i)) << t << " " << i;
      if (ended) {
        auto& env = static_cast<LaneKeepingEnv&>(batch.env(i));
        EXPECT_EQ(env.info().episode_step, 0);  // already reset
        EXPECT_NE(batch.final_observations()[2 * i], batch.observations()[2 * i]);
      }
    }
    trace.insert(trace.end(), batch.observations().begin(), batch.observations().end());
  }
  VectorEnv again = make();
  std::vector<double> trace2;
  for (int t = 1; t <= 6; ++t) {
    again.step(actions);
    trace2.insert(trace2.end(), again.observations().begin(), again.observations().end());
  }
  EXPECT_EQ(trace, trace2);
}

TEST(VectorEnv, EachEnvReplaysAsASingleEnvOnItsOwnSeedStream) {
  // The documented contract: env i resets with seeds from Rng(seed, i) (or from the stream it was
  // given), first at construction, then after every episode; terminations (departures,
  // after_departure = terminate) included.
  auto setup = shipped();
  setup.env.after_departure = AfterDeparture::kTerminate;
  setup.env.max_episode_steps = 40;
  constexpr std::size_t kEnvs = 3;
  for (const bool given_streams : {false, true}) {
    SCOPED_TRACE(given_streams ? "streams Rng(100 + i)" : "seed 21");
    auto stream = [&](std::size_t i) { return given_streams ? Rng(100 + i) : Rng(21, i); };
    std::vector<std::unique_ptr<Env>> envs;
    for (std::size_t i = 0; i < kEnvs; ++i) envs.push_back(std::make_unique<LaneKeepingEnv>(setup));
    std::vector<Rng> given;
    for (std::size_t i = 0; i < kEnvs; ++i) given.push_back(stream(i));
    VectorEnv batch = given_streams ? VectorEnv(std::move(envs), std::move(given)) : VectorEnv(std::move(envs), 21);

    std::vector<LaneKeepingEnv> singles;
    std::vector<Rng> streams;
    std::vector<std::array<double, 2>> obs(kEnvs);
    for (std::size_t i = 0; i < kEnvs; ++i) {
      singles.emplace_back(setup);
      streams.push_back(stream(i));
      singles[i].reset(streams[i].next_u64(), obs[i]);
    }
    Rng actions(5);
    int terminations = 0, truncations = 0;
    double act[kEnvs], risk[1];
    for (int t = 0; t < 400; ++t) {
      for (auto& a : act) a = actions.uniform(-0.08, 0.08);
      batch.step(act);
      for (std::size_t i = 0; i < kEnvs; ++i) {
        const StepResult r = singles[i].step({&act[i], 1}, obs[i], risk);
        ASSERT_EQ(batch.results()[i].terminated, r.terminated) << t << " " << i;
        ASSERT_EQ(batch.results()[i].truncated, r.truncated) << t << " " << i;
        ASSERT_EQ(batch.rewards()[i], r.reward);
        ASSERT_EQ(batch.risks()[i], risk[0]);
        if (r.terminated || r.truncated) {
          ASSERT_EQ(batch.final_observations()[2 * i], obs[i][0]);
          ASSERT_EQ(batch.final_observations()[2 * i + 1], obs[i][1]);
          terminations += r.terminated;
          truncations += r.truncated;
          singles[i].reset(streams[i].next_u64(), obs[i]);
        }
        ASSERT_EQ(batch.observations()[2 * i], obs[i][0]);
        ASSERT_EQ(batch.observations()[2 * i + 1], obs[i][1]);
      }
    }
    EXPECT_GT(terminations, 0);
    EXPECT_GT(truncations, 0);
  }
  std::vector<std::unique_ptr<Env>> two;
  for (int i = 0; i < 2; ++i) two.push_back(std::make_unique<LaneKeepingEnv>(setup));
  std::vector<Rng> one(1);
  EXPECT_THROW(VectorEnv(std::move(two), std::move(one)), std::invalid_argument);  // a stream per env
}

TEST(VectorEnv, StepDoesNotAllocate) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  const auto setup = shipped();
  std::vector<std::unique_ptr<Env>> envs;
  for (int i = 0; i < 4; ++i) envs.push_back(std::make_unique<LaneKeepingEnv>(setup));
  VectorEnv batch(std::move(envs), 3);
  const double actions[4] = {0.3, -0.3, 0.01, 0.0};  // departures and resets included
  const test::AllocationGuard guard;
  for (int t = 0; t < 2000; ++t) batch.step(actions);
  EXPECT_EQ(guard.count(), 0u);
}

TEST(VectorEnv, RejectsNullAndMismatchedEnvironments) {
  std::vector<std::unique_ptr<Env>> none;
  EXPECT_THROW(VectorEnv(std::move(none), 1), std::invalid_argument);
  std::vector<std::unique_ptr<Env>> with_null;
  with_null.push_back(nullptr);
  EXPECT_THROW(VectorEnv(std::move(with_null), 1), std::invalid_argument);
}

TEST(LaneKeepingBaseline, SteersAgainstTheErrorAndRespectsItsLimit) {
  const LaneKeepingBaseline b;
  EXPECT_LT(b.steer_rad(0.01, 0.0), 0.0);  // left of the centre: steer right
  EXPECT_GT(b.steer_rad(0.0, -0.001), 0.0);
  EXPECT_DOUBLE_EQ(b.steer_rad(-10.0, 0.0), b.max_steer_rad);
  EXPECT_DOUBLE_EQ(b.steer_rad(10.0, 0.0), -b.max_steer_rad);
}

TEST(LaneKeepingConfig, PresetLoadsAndBadValuesNameTheKey) {
  auto expect_error = [](const std::string& assignment, const std::string& needle) {
    Config config = Config::load(assets_dir() + "/presets/lane_keeping.toml");
    config.set_override(assignment);
    EXPECT_THAT([&] { load_lane_keeping(config); },
                testing::ThrowsMessage<std::runtime_error>(testing::HasSubstr(needle)))
        << assignment;
  };
  expect_error("env.speed_kmh=-5", "env.speed_kmh");
  expect_error("env.speed_kmh=\"fast\"", "expected a number");
  expect_error("env.max_episode_steps=2.5", "expected an integer");
  expect_error("env.after_departure=teleport", "'teleport' is not one of: recover, terminate");
  expect_error("env.start_lateral_max_m=2", "starts outside the lane");
  expect_error("env.road=/nonexistent/road.csv", "/nonexistent/road.csv");
  expect_error("vehicle.mass_kg=0", "vehicle.mass_kg");
  expect_error("env.start_stretch_index=3", "env.start_stretch_index");
  expect_error("env.dynamics=unicycle", "'unicycle' is not one of: bicycle, bullet");
}

TEST(LaneKeepingConfig, BulletKeysAreReadForBulletDynamicsOnly) {
  const auto load = [](const std::vector<std::string>& overrides) {
    Config config = Config::load(assets_dir() + "/presets/lane_keeping.toml");
    for (const auto& o : overrides) config.set_override(o);
    LaneKeepingSetup setup = load_lane_keeping(config);
    return std::make_pair(setup, config.has("vehicle.friction_coefficient"));
  };
  const auto [bullet, given] =
      load({"env.dynamics=bullet", "env.bullet_tyres=stock", "vehicle.friction_coefficient=0.5"});
  EXPECT_EQ(bullet.env.dynamics, Dynamics::kBullet);
  EXPECT_EQ(bullet.env.bullet.tyres, TyreModel::kStock);
  EXPECT_DOUBLE_EQ(bullet.env.bullet.friction_coefficient, 0.5);
  EXPECT_TRUE(given);
  // With the bicycle the Bullet keys stay unread, so the CLI's unused-key check names them.
  Config config = Config::load(assets_dir() + "/presets/lane_keeping.toml");
  config.set_override("vehicle.friction_coefficient=0.5");
  load_lane_keeping(config);
  load_lane_keeping_baseline(config);
  EXPECT_THAT([&] { config.check_all_used(); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("vehicle.friction_coefficient")));
  EXPECT_THAT(
      [&] {
        load({"env.dynamics=bullet", "env.physics_hz=75"});
      },
      testing::ThrowsMessage<ConfigError>(testing::HasSubstr("env.physics_hz")));
}

}  // namespace
}  // namespace kerb::sim
