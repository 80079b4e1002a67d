// Tests of the one rollout loop (rollout.hpp): against a hand-written loop on the real tasks, its step
// cap, the hook's values and early stop, refused steps, the caller's buffers and no allocation.
#include "kerb/sim/rollout.hpp"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "support/alloc_counter.hpp"

namespace kerb::sim {
namespace {

LaneKeepingSetup lane_keeping_setup() {
  Config config = Config::load(assets_dir() + "/presets/lane_keeping.toml");
  return load_lane_keeping(config);
}

IntersectionSetup intersection_setup() {
  Config config = Config::load(assets_dir() + "/presets/intersection.toml");
  return load_intersection(config);
}

// A world without a time limit: observation {steps taken}, action {a}, reward a, risk {1 on step
// `risky_step` (1-based), else 0}; never ends.
class EndlessEnv final : public Env {
 public:
  explicit EndlessEnv(int risky_step) : risky_step_(risky_step) {
    spec_.name = "endless";
    spec_.observation_names = {"steps"};
    spec_.action_names = {"a"};
    spec_.risk_names = {"risky"};
    spec_.action_low = {-1.0};
    spec_.action_high = {1.0};
  }
  const EnvSpec& spec() const override { return spec_; }
  void reset(std::uint64_t, std::span<double> observation) override {
    steps_ = 0;
    observation[0] = 0.0;
  }
  StepResult step(std::span<const double> action, std::span<double> observation,
                  std::span<double> risk) override {
    StepResult r;
    if (!std::isfinite(action[0])) {
      r.status = StepStatus::kInvalidAction;
      return r;
    }
    ++steps_;
    observation[0] = steps_;
    risk[0] = steps_ == risky_step_ ? 1.0 : 0.0;
    r.reward = action[0];
    return r;
  }

 private:
  EnvSpec spec_;
  int risky_step_;
  int steps_ = 0;
};

// The lane-keeping baseline as a rollout policy.
auto baseline_steer() {
  return [b = LaneKeepingBaseline{}](std::span<const double> o, std::span<double> a) {
    a[0] = b.steer_rad(o[0], o[1]);
  };
}

bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

TEST(Rollout, IsTheHandWrittenLoopToTheBit) {
  const LaneKeepingSetup setup = lane_keeping_setup();
  LaneKeepingEnv by_hand(setup), rolled(setup);
  // The hand-written loop every evaluation used to have.
  struct Row {
    std::array<double, 2> observation;
    double action, reward, risk;
    bool terminated, truncated;
  };
  std::vector<Row> expected;
  double obs[2], risk[1], act[1];
  by_hand.reset(5, obs);
  double expected_return = 0.0;
  for (;;) {
    act[0] = LaneKeepingBaseline{}.steer_rad(obs[0], obs[1]);
    const StepResult r = by_hand.step(act, obs, risk);
    ASSERT_EQ(r.status, StepStatus::kOk);
    expected_return += r.reward;
    expected.push_back({{obs[0], obs[1]}, act[0], r.reward, risk[0], r.terminated, r.truncated});
    if (r.terminated || r.truncated) break;
  }
  Rollout rollout(rolled);
  std::size_t k = 0;
  const RolloutResult result = rollout.run(5, baseline_steer(), [&](const RolloutStep& s) {
    ASSERT_LT(k, expected.size());
    const Row& e = expected[k];
    EXPECT_EQ(s.index, static_cast<int>(k));
    ASSERT_EQ(s.observation.size(), 2u);
    EXPECT_TRUE(same_bits(s.observation[0], e.observation[0]) &&
                same_bits(s.observation[1], e.observation[1]))
        << k;
    EXPECT_TRUE(same_bits(s.action[0], e.action)) << k;
    EXPECT_TRUE(same_bits(s.result.reward, e.reward)) << k;
    EXPECT_TRUE(same_bits(s.risk[0], e.risk)) << k;
    EXPECT_EQ(s.result.terminated, e.terminated);
    EXPECT_EQ(s.result.truncated, e.truncated);
    ++k;
  });
  EXPECT_EQ(k, expected.size());
  EXPECT_EQ(result.steps, static_cast<int>(expected.size()));
  EXPECT_EQ(result.steps, setup.env.max_episode_steps);
  EXPECT_TRUE(same_bits(result.episode_return, expected_return));
  EXPECT_EQ(result.end, RolloutEnd::kTruncated);
  EXPECT_EQ(result.status, StepStatus::kOk);
  EXPECT_TRUE(rollout.done());
  EXPECT_FALSE(rollout.step(baseline_steer()));  // over: no further step
  EXPECT_EQ(rollout.result().steps, result.steps);
}

TEST(Rollout, EndsAsTheEnvironmentEndsTheEpisode) {
  const IntersectionSetup setup = intersection_setup();
  IntersectionEnv env(setup);
  Rollout rollout(env);
  const auto constant_speed = [](std::span<const double>, std::span<double> a) {
    for (double& x : a) x = 0.0;
  };
  int collisions = 0, successes = 0;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const RolloutResult r = rollout.run(seed, constant_speed, [](const RolloutStep&) {});
    // A collision or every vehicle passing terminates, else the time limit truncates.
    EXPECT_EQ(r.end, rollout.last().result.terminated ? RolloutEnd::kTerminated : RolloutEnd::kTruncated);
    EXPECT_TRUE(rollout.last().result.terminated || rollout.last().result.truncated);
    EXPECT_EQ(r.steps, (env.info().episode_step + setup.env.action_repeat - 1) / setup.env.action_repeat);
    collisions += env.info().collision ? 1 : 0;
    successes += env.info().success ? 1 : 0;
  }
  EXPECT_GT(collisions, 0);
  EXPECT_GT(successes, 0);
}

TEST(Rollout, StepCapEndsAnEpisodeWithoutATimeLimit) {
  EndlessEnv env(0);
  Rollout rollout(env, RolloutOptions{1000});
  int hooked = 0;
  const RolloutResult r = rollout.run(
      1, [](std::span<const double>, std::span<double> a) { a[0] = 0.5; },
      [&](const RolloutStep&) { ++hooked; });
  EXPECT_EQ(r.end, RolloutEnd::kStepCap);
  EXPECT_EQ(r.steps, 1000);
  EXPECT_EQ(hooked, 1000);  // the capped step is shown too
  EXPECT_DOUBLE_EQ(r.episode_return, 500.0);
  EXPECT_EQ(rollout.observation()[0], 1000.0);
  // A cap the environment's own time limit reaches first does not bind.
  LaneKeepingEnv lane(lane_keeping_setup());
  Rollout capped(lane, RolloutOptions{10'000});
  EXPECT_EQ(capped.run(2, baseline_steer()).end, RolloutEnd::kTruncated);
  Rollout short_cap(lane, RolloutOptions{17});
  const RolloutResult s = short_cap.run(2, baseline_steer());
  EXPECT_EQ(s.end, RolloutEnd::kStepCap);
  EXPECT_EQ(s.steps, 17);
  EXPECT_EQ(lane.info().episode_step, 17);
}

TEST(Rollout, HookSeesEachStepAndCanStopAtTheFirstRisk) {
  EndlessEnv env(6);
  Rollout rollout(env, RolloutOptions{100});
  std::vector<int> indices;
  const RolloutResult r = rollout.run(
      1,
      [](std::span<const double> o, std::span<double> a) { a[0] = 0.1 * o[0]; },  // acts on the step's input
      [&](const RolloutStep& s) {
        indices.push_back(s.index);
        EXPECT_EQ(s.observation[0], s.index + 1.0);  // the observation after the step
        EXPECT_DOUBLE_EQ(s.action[0], 0.1 * s.index);
        EXPECT_DOUBLE_EQ(s.result.reward, s.action[0]);
        EXPECT_EQ(s.risk[0], s.index == 5 ? 1.0 : 0.0);
        EXPECT_EQ(s.result.status, StepStatus::kOk);
        return s.risk[0] > 0.0 ? RolloutControl::kStop : RolloutControl::kContinue;
      });
  EXPECT_EQ(r.end, RolloutEnd::kStopped);
  EXPECT_EQ(r.steps, 6);
  EXPECT_EQ(indices, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_DOUBLE_EQ(r.episode_return, 0.1 * (0 + 1 + 2 + 3 + 4 + 5));
  // A stop on the step that ends the episode anyway keeps the episode's own end.
  LaneKeepingEnv lane(lane_keeping_setup());
  Rollout last(lane);
  const RolloutResult t = last.run(3, baseline_steer(), [](const RolloutStep& s) {
    return s.result.truncated ? RolloutControl::kStop : RolloutControl::kContinue;
  });
  EXPECT_EQ(t.end, RolloutEnd::kTruncated);
}

TEST(Rollout, ARefusedStepEndsTheEpisodeUnshown) {
  LaneKeepingEnv env(lane_keeping_setup());
  Rollout rollout(env);
  int hooked = 0;
  const auto nan_after_three = [&](std::span<const double>, std::span<double> a) {
    a[0] = hooked < 3 ? 0.0 : std::numeric_limits<double>::quiet_NaN();
  };
  const RolloutResult r = rollout.run(1, nan_after_three, [&](const RolloutStep&) { ++hooked; });
  EXPECT_EQ(r.end, RolloutEnd::kFailed);
  EXPECT_EQ(r.status, StepStatus::kInvalidAction);
  EXPECT_EQ(r.steps, 3);
  EXPECT_EQ(hooked, 3);
  EXPECT_EQ(rollout.last().result.status, StepStatus::kInvalidAction);
  EXPECT_FALSE(rollout.step(nan_after_three));
  // reset() starts afresh.
  hooked = 0;
  rollout.reset(1);
  EXPECT_EQ(rollout.end(), RolloutEnd::kRunning);
  EXPECT_EQ(rollout.result().steps, 0);
  EXPECT_EQ(rollout.result().episode_return, 0.0);
  EXPECT_EQ(rollout.result().status, StepStatus::kOk);
}

TEST(Rollout, StepsInTheCallersBuffersAndChecksTheirSizes) {
  LaneKeepingEnv env(lane_keeping_setup());
  std::array<double, 2> obs{};
  std::array<double, 1> act{}, risk{};
  Rollout rollout(env, obs, act, risk);
  EXPECT_EQ(rollout.observation().data(), obs.data());
  rollout.reset(4);
  const std::array<double, 2> start = obs;
  EXPECT_TRUE(rollout.step(baseline_steer()));
  EXPECT_EQ(act[0], LaneKeepingBaseline{}.steer_rad(start[0], start[1]));
  EXPECT_EQ(rollout.last().observation.data(), obs.data());
  EXPECT_EQ(rollout.last().action.data(), act.data());
  EXPECT_EQ(rollout.last().risk.data(), risk.data());
  std::array<double, 3> wrong{};
  EXPECT_THROW(Rollout(env, wrong, act, risk), std::invalid_argument);
  EXPECT_THROW(Rollout(env, obs, wrong, risk), std::invalid_argument);
  EXPECT_THROW(Rollout(env, obs, act, wrong), std::invalid_argument);
  // Moved, it keeps stepping in the same buffers.
  Rollout own(env);
  const double* own_obs = own.observation().data();
  Rollout moved(std::move(own));
  EXPECT_EQ(moved.observation().data(), own_obs);
  EXPECT_EQ(moved.run(4, baseline_steer()).end, RolloutEnd::kTruncated);
}

TEST(Rollout, StartsFromTheEnvironmentsCurrentState) {
  const LaneKeepingSetup setup = lane_keeping_setup();
  LaneKeepingEnv by_hand(setup), rolled(setup);
  double obs[2], risk[1], act[1];
  by_hand.reset_to(100.0, 0.2, -0.01, obs);
  double expected = 0.0;
  for (int t = 0;; ++t) {
    act[0] = LaneKeepingBaseline{}.steer_rad(obs[0], obs[1]);
    const StepResult r = by_hand.step(act, obs, risk);
    expected += r.reward;
    if (r.terminated || r.truncated) break;
  }
  Rollout rollout(rolled);
  EXPECT_EQ(rollout.end(), RolloutEnd::kNotStarted);
  EXPECT_FALSE(rollout.step(baseline_steer()));  // not begun: nothing stepped
  rolled.reset_to(100.0, 0.2, -0.01, rollout.observation());
  rollout.start_from_current_state();
  const RolloutResult r = rollout.run(baseline_steer());
  EXPECT_TRUE(same_bits(r.episode_return, expected));
  EXPECT_EQ(r.steps, setup.env.max_episode_steps);
}

TEST(Rollout, LockstepEpisodesMatchWholeOnes) {
  const LaneKeepingSetup setup = lane_keeping_setup();
  LaneKeepingEnv a(setup), b(setup), whole(setup);
  Rollout ra(a), rb(b), rw(whole);
  ra.reset(8);
  rb.reset(9);
  while (!ra.done() || !rb.done()) {
    if (!ra.done()) {
      EXPECT_TRUE(ra.step(baseline_steer()));
    }
    if (!rb.done()) {
      EXPECT_TRUE(rb.step(baseline_steer()));
    }
  }
  EXPECT_TRUE(same_bits(ra.result().episode_return, rw.run(8, baseline_steer()).episode_return));
  EXPECT_TRUE(same_bits(rb.result().episode_return, rw.run(9, baseline_steer()).episode_return));
}

TEST(Rollout, RunsEpisodesWithoutAllocating) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  LaneKeepingEnv lane(lane_keeping_setup());
  IntersectionEnv crossing(intersection_setup());
  Rollout on_lane(lane), on_crossing(crossing);
  const IntersectionBaseline planner(intersection_setup());
  const auto plan = [&](std::span<const double>, std::span<double> a) {
    const auto accel = planner.accelerations(crossing.state());
    for (std::size_t i = 0; i < a.size(); ++i) a[i] = accel[i];
  };
  double sum = 0.0;
  const auto add_risk = [&](const RolloutStep& s) { sum += s.risk[0]; };
  on_lane.run(1, baseline_steer(), add_risk);  // warm-up
  on_crossing.run(1, plan, add_risk);
  const test::AllocationGuard guard;
  for (std::uint64_t seed = 2; seed < 12; ++seed) {
    on_lane.run(seed, baseline_steer(), add_risk);
    on_crossing.run(seed, plan, add_risk);
  }
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_GE(sum, 0.0);
}

}  // namespace
}  // namespace kerb::sim
