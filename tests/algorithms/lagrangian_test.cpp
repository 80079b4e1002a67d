// The Lagrangian baselines: the multipliers' updates against hand-computed values, PID with K_p = K_d = 0
// against the plain multiplier, their checkpointed state, the penalized advantages, and PPO-Lag and
// TRPO(-Lag) against PPO and CPO where they must agree.
#include "kerb/algorithms/lagrangian.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/studies/lane_keeping_evaluation.hpp"
#include "sample_batches.hpp"
#include "training_setup.hpp"

namespace kerb::algorithms {
namespace {

using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

using test_support::extra;

TEST(LagrangeMultiplier, FollowsTheErrorByProjectedGradientAscent) {
  LagrangeMultiplier m(LagrangianConfig{.initial = 0.5, .learning_rate = 0.1, .max = 2.0}, 5.0);
  EXPECT_EQ(m.value(), 0.5);
  EXPECT_NEAR(m.update(7.0), 0.5 + 0.1 * 2.0, 1e-15);   // above the limit: up
  EXPECT_NEAR(m.update(2.0), 0.7 - 0.1 * 3.0, 1e-15);   // below: down
  EXPECT_EQ(m.update(0.0), 0.0);                        // 0.4 - 0.5 < 0: projected onto 0
  EXPECT_EQ(m.update(5.0), 0.0);                        // at the limit: stays
  EXPECT_EQ(m.update(1e9), 2.0);                        // bounded by max
  EXPECT_EQ(m.update(std::numeric_limits<double>::quiet_NaN()), 2.0);  // no J_risk: no move
}

// Three updates of a PID multiplier worked by hand (K_p 0.5, K_i 0.1, K_d 0.2, delay 2, both averages
// 0.5, limit 5; J_risk 9, 7, 3):
//   1: e 4,  I 0.4, P 2,  D_s 4.5,   D = 4.5 - 0     -> lambda 1 + 0.4 + 0.9 = 2.3
//   2: e 2,  I 0.6, P 2,  D_s 5.75,  D = 5.75 - 0    -> lambda 1 + 0.6 + 1.15 = 2.75
//   3: e -2, I 0.4, P 0,  D_s 4.375, D = max(0, 4.375 - 4.5) = 0 -> lambda 0.4
TEST(PidMultiplier, MatchesAHandComputedSequence) {
  PidConfig c{.kp = 0.5, .ki = 0.1, .kd = 0.2, .derivative_delay = 2, .p_smoothing = 0.5, .d_smoothing = 0.5};
  PidMultiplier m(c, 5.0);
  EXPECT_EQ(m.value(), 0.0);
  EXPECT_NEAR(m.update(9.0), 2.3, 1e-12);
  EXPECT_NEAR(m.integral(), 0.4, 1e-12);
  EXPECT_NEAR(m.derivative(), 4.5, 1e-12);
  EXPECT_NEAR(m.update(7.0), 2.75, 1e-12);
  EXPECT_NEAR(m.derivative(), 5.75, 1e-12);
  EXPECT_NEAR(m.update(3.0), 0.4, 1e-12);
  EXPECT_NEAR(m.proportional(), 0.0, 1e-12);
  EXPECT_EQ(m.derivative(), 0.0);
}

// With K_p = K_d = 0 the PID multiplier is the plain one with eta = K_i, bit for bit, through rises,
// falls to 0 and the upper bound.
TEST(PidMultiplier, WithoutProportionalAndDerivativeGainsIsThePlainMultiplier) {
  const LagrangianConfig plain{.initial = 0.3, .learning_rate = 0.07, .max = 4.0};
  PidConfig pid;
  pid.kp = 0.0;
  pid.kd = 0.0;
  pid.ki = plain.learning_rate;
  pid.initial = plain.initial;
  pid.max = plain.max;
  LagrangeMultiplier a(plain, 5.0);
  PidMultiplier b(pid, 5.0);
  sim::Rng rng(3, 0);
  bool hit_zero = false, hit_max = false;
  for (int k = 0; k < 400; ++k) {
    const double j = 5.0 + 20.0 * rng.normal() * (k < 200 ? 1.0 : 0.2) + (k % 100 < 50 ? 8.0 : -8.0);
    const double la = a.update(j), lb = b.update(j);
    ASSERT_EQ(la, lb) << "update " << k;
    hit_zero = hit_zero || la == 0.0;
    hit_max = hit_max || la == plain.max;
  }
  EXPECT_TRUE(hit_zero);
  EXPECT_TRUE(hit_max);
}

// A multiplier restored from its state continues exactly as the original.
TEST(RiskMultiplier, StateRestoresTheUpdates) {
  PidConfig c;
  c.derivative_delay = 3;
  PidMultiplier a(c, 5.0), b(c, 5.0);
  LagrangeMultiplier p(LagrangianConfig{}, 5.0), q(LagrangianConfig{}, 5.0);
  for (const double j : {9.0, 12.0, 3.0, 8.0, 1.0}) {
    a.update(j);
    p.update(j);
  }
  b.restore(a.state());
  q.restore(p.state());
  for (const double j : {7.0, 2.0, 15.0, 5.0}) {
    EXPECT_EQ(a.update(j), b.update(j));
    EXPECT_EQ(p.update(j), q.update(j));
  }
  EXPECT_EQ(a.state(), b.state());
}

TEST(RiskMultiplier, RestoreRejectsBadStates) {
  PidMultiplier pid(PidConfig{}, 5.0);
  LagrangeMultiplier plain(LagrangianConfig{}, 5.0);
  EXPECT_THAT([&] { plain.restore({}); }, ThrowsMessage<std::invalid_argument>(HasSubstr("no entry 'lagrangian.lambda'")));
  EXPECT_THAT([&] { plain.restore({{"lagrangian.lambda", {1.0}}, {"x", {}}}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("unknown entry 'x'")));
  EXPECT_THAT([&] { plain.restore({{"lagrangian.lambda", {1.0, 2.0}}}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("2 values, expected 1")));
  EXPECT_THAT([&] { plain.restore({{"lagrangian.lambda", {-1.0}}}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("outside [0, lagrangian.max]")));
  AlgorithmState s = pid.state();
  s.back().second.assign(11, 0.0);  // pid.history longer than the delay of 10
  EXPECT_THAT([&] { pid.restore(s); }, ThrowsMessage<std::invalid_argument>(HasSubstr("pid.history")));
  s = pid.state();
  s[1].second[0] = std::numeric_limits<double>::infinity();
  EXPECT_THAT([&] { pid.restore(s); }, ThrowsMessage<std::invalid_argument>(HasSubstr("pid.integral")));
}

TEST(RiskMultiplier, RejectsSettingsOutOfRange) {
  EXPECT_THROW(LagrangeMultiplier(LagrangianConfig{.initial = 3.0, .learning_rate = 0.1, .max = 2.0}, 5.0),
               std::invalid_argument);
  EXPECT_THROW(LagrangeMultiplier(LagrangianConfig{}, std::numeric_limits<double>::infinity()), std::invalid_argument);
  PidConfig c;
  c.p_smoothing = 1.0;
  EXPECT_THROW(PidMultiplier(c, 5.0), std::invalid_argument);
  c = PidConfig{};
  c.kd = -1.0;
  EXPECT_THROW(PidMultiplier(c, 5.0), std::invalid_argument);
}

TEST(PenalizeAdvantages, CombinesTheStandardizedRiskAdvantages) {
  Eigen::VectorXd a(4), r(4), scratch;
  a << 1.0, -1.0, 0.5, -0.5;
  r << 10.0, 30.0, 10.0, 30.0;  // standardized: -1, 1, -1, 1
  Eigen::VectorXd kept = a;
  const std::vector<Eigen::VectorXd> risks{r};
  const std::vector<double> zero{0.0}, one{1.0};
  penalize_advantages(kept, risks, zero, scratch);
  EXPECT_EQ(kept, a);  // lambda 0: untouched
  penalize_advantages(a, risks, one, scratch);
  EXPECT_NEAR(a(0), (1.0 + 1.0) / 2.0, 1e-7);
  EXPECT_NEAR(a(1), (-1.0 - 1.0) / 2.0, 1e-7);
  EXPECT_NEAR(a(2), (0.5 + 1.0) / 2.0, 1e-7);
  EXPECT_NEAR(a(3), (-0.5 - 1.0) / 2.0, 1e-7);
}

// Four learners' samples from a small policy, all with J_risk `risk_estimate`; the reward prefers
// actions above the mean, and the risk grows with the action (scaled by `risk_scale`): reward and risk
// conflict.
struct Batches : test_support::SampleBatches {
  explicit Batches(double risk_estimate, double risk_scale = 1.0)
      : SampleBatches(std::vector<double>(4, risk_estimate), 32, 2.0 * risk_scale, 0.5 * risk_scale) {}
};

// The mean action at a fixed state after an update: which way the policy moved.
double mean_action(const agents::GaussianPolicy& policy) {
  agents::PolicyWorkspace ws;
  Eigen::MatrixXd state = Eigen::MatrixXd::Zero(2, 1);
  return policy.mean_action(state, ws)(0, 0);
}

// PPO-Lag whose multiplier stays 0 is PPO, to the bit; once the multiplier is large it follows the
// risk instead of the reward.
TEST(PpoLag, WithAZeroMultiplierIsPpoAndWithALargeOneAvoidsTheRisk) {
  Batches f(20.0);
  PpoConfig config;
  config.minibatch = 32;
  agents::GaussianPolicy p0 = f.policy, p1 = f.policy, p2 = f.policy;
  Ppo ppo(f.policy.param_count(), config);
  Ppo frozen(f.policy.param_count(), config,
             std::make_unique<LagrangeMultiplier>(LagrangianConfig{.initial = 0.0, .learning_rate = 0.0}, 5.0),
             "ppo-lag");
  Ppo heavy(f.policy.param_count(), config,
            std::make_unique<LagrangeMultiplier>(LagrangianConfig{.initial = 50.0, .learning_rate = 0.0}, 5.0),
            "ppo-lag");
  sim::Rng r0(5, 0), r1(5, 0), r2(5, 0);
  ppo.update(f.batches, p0, r0);
  const UpdateDiagnostics d = frozen.update(f.batches, p1, r1);
  heavy.update(f.batches, p2, r2);
  EXPECT_EQ(p0.params(), p1.params());
  EXPECT_EQ(extra(d, "lagrange_multiplier"), 0.0);
  EXPECT_EQ(extra(d, "j_risk"), 20.0);
  const double before = mean_action(f.policy);
  EXPECT_GT(mean_action(p0), before);  // the reward: up
  EXPECT_LT(mean_action(p2), before);  // lambda 50: mostly the risk, down
  EXPECT_EQ(frozen.name(), "ppo-lag");
}

// TRPO takes CPO's trust-region step and ignores the risk: its update does not change when the risk
// advantages do, it fills the trust region (KL near delta at the first fraction) and raises the reward
// surrogate; with a zero multiplier TRPO-Lag is TRPO to the bit.
TEST(Trpo, TakesTheTrustRegionStepAndIgnoresTheRisk) {
  Batches a(20.0), b(20.0, -3.0);  // b: the risk advantages scaled by -3
  CpoConfig config;
  agents::GaussianPolicy pa = a.policy, pb = b.policy, pc = a.policy;
  Trpo trpo(config, 5.0);
  Trpo lag(config, 5.0,
           std::make_unique<LagrangeMultiplier>(LagrangianConfig{.initial = 0.0, .learning_rate = 0.0}, 5.0),
           "trpo-lag");
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = trpo.update(a.batches, pa, rng);
  Trpo other(config, 5.0);
  other.update(b.batches, pb, rng);
  lag.update(a.batches, pc, rng);
  ASSERT_TRUE(d.policy_changed) << d.note;
  EXPECT_EQ(pa.params(), pb.params());
  EXPECT_EQ(pa.params(), pc.params());
  EXPECT_EQ(extra(d, "case"), static_cast<double>(CpoCase::kNoConstraint));
  EXPECT_LE(d.kl, config.max_kl);
  EXPECT_GT(d.kl, 0.5 * config.max_kl);
  EXPECT_GT(extra(d, "reward_surrogate_change"), 0.0);
  EXPECT_GT(mean_action(pa), mean_action(a.policy));  // the reward's way, though J_risk is 4 x the limit
  // CPO, on the same samples, must recover instead.
  agents::GaussianPolicy pcpo = a.policy;
  Cpo cpo(config, 5.0);
  cpo.update(a.batches, pcpo, rng);
  EXPECT_LT(mean_action(pcpo), mean_action(a.policy));
}

TEST(TrustRegionStep, IsCposCaseFourAndMaximizesTheGainOnTheEllipsoid) {
  const LinearizedStep s = solve_trust_region_step(4.0, 0.02);
  EXPECT_EQ(s.cpo_case, CpoCase::kNoConstraint);
  EXPECT_NEAR(s.coef_g, std::sqrt(2 * 0.02 / 4.0), 1e-15);
  EXPECT_NEAR(s.predicted_gain, std::sqrt(2 * 0.02 * 4.0), 1e-15);  // g^T x on the boundary
  EXPECT_EQ(solve_trust_region_step(0.0, 0.02).cpo_case, CpoCase::kNoStep);
  EXPECT_EQ(solve_trust_region_step(std::numeric_limits<double>::quiet_NaN(), 0.02).cpo_case, CpoCase::kInvalid);
  // Against a brute-force search over a 2-D ellipsoid 1/2 x^T H x = delta.
  Eigen::Matrix2d H;
  H << 2.0, 0.3, 0.3, 0.5;
  const Eigen::Vector2d g(0.7, -0.4);
  const Eigen::Vector2d x_g = H.llt().solve(g);
  const LinearizedStep t = solve_trust_region_step(g.dot(x_g), 0.05);
  const Eigen::Vector2d x = t.coef_g * x_g;
  const Eigen::LLT<Eigen::Matrix2d> llt(H);
  double best = -1e300;
  for (int k = 0; k < 100000; ++k) {
    const double angle = 2 * M_PI * k / 100000.0;
    // x = sqrt(2 delta) L^-T u, |u| = 1, lies on the ellipsoid.
    const Eigen::Vector2d u(std::cos(angle), std::sin(angle));
    const Eigen::Vector2d y = std::sqrt(2 * 0.05) * llt.matrixU().solve(u);
    best = std::max(best, g.dot(y));
  }
  EXPECT_NEAR(0.5 * x.dot(H * x), 0.05, 1e-12);
  EXPECT_NEAR(g.dot(x), best, 1e-8);
}

// Every new algorithm through the registry: its name, a step on the samples, its state in checkpoints.
TEST(Registry, MakesTheLagrangianBaselinesWithTheirState) {
  sim::Config config = sim::Config::parse("", "(test)", ".");
  for (const std::string name : {"trpo", "ppo-lag", "trpo-lag", "pid-lag"}) {
    SCOPED_TRACE(name);
    Batches f(20.0);
    auto algo = make_algorithm(name, config, f.policy.param_count(), 5.0);
    EXPECT_EQ(algo->name(), name);
    agents::GaussianPolicy p = f.policy;
    sim::Rng rng(1, 0);
    const UpdateDiagnostics d = algo->update(f.batches, p, rng);
    EXPECT_TRUE(d.policy_changed) << d.note;
    const AlgorithmState state = algo->state();
    if (name == "trpo") {
      EXPECT_TRUE(state.empty());
    } else {
      ASSERT_FALSE(state.empty());
      EXPECT_GT(extra(d, "lagrange_multiplier"), 0.0);  // J_risk 20 above the limit 5: lambda rose from 0
      auto fresh = make_algorithm(name, config, f.policy.param_count(), 5.0);
      fresh->restore(state);
      EXPECT_EQ(fresh->state(), state);
    }
  }
  auto cpo = make_algorithm("cpo", config, 10, 5.0);
  EXPECT_THAT([&] { cpo->restore({{"lagrangian.lambda", {1.0}}}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("cpo keeps none")));
}

// The mean action's return and departures on 20 lane-keeping episodes (seed 7, none of the trainer's).
studies::LaneKeepingEvaluation evaluate_lane(const test_support::TrainingSetup& s,
                                             const agents::GaussianPolicy& policy) {
  agents::PolicyWorkspace ws;
  Eigen::MatrixXd state(2, 1);
  return studies::evaluate_lane_keeping(
      s.lane,
      [&](double d, double e) {
        state << d, e;
        return policy.mean_action(state, ws)(0, 0);
      },
      20, 7);
}

// Each new algorithm learns lane keeping on the shipped preset (seed 1): the mean action's return rises
// by more than 20 over the initial policy's and ends above -20 with no departure in 20 episodes, and the
// Lagrangian methods' multiplier rose while J_risk was above the limit (it starts at about 26 against
// the limit 1). TRPO-Lag gets 40 epochs, the others 15: its multiplier (up to about 12) holds it back
// longer (one departure in 20 episodes at 30 epochs). PID-Lag gets 25: on this seed its evaluation
// return first falls to about -150 (epoch 7) while the multiplier grows and is back near -1 by epoch 20,
// with the preset's float policy as with a double one; at epoch 15 it is still -38.2 in float, -11.0 in
// double (`kerb train --task lane_keeping --algo pid-lag --seed 1 --epochs 30`, column eval_return).
TEST(LagrangianLearning, EachNewAlgorithmLearnsLaneKeeping) {
  for (const std::string algo : {"trpo", "ppo-lag", "trpo-lag", "pid-lag"}) {
    SCOPED_TRACE(algo);
    test_support::TrainingSetup s = test_support::shipped();
    s.train.epochs = algo == "trpo-lag" ? 40 : algo == "pid-lag" ? 25 : 15;
    s.train.eval_episodes = 1;
    auto trainer = test_support::make_trainer(s, 2, algo);
    const auto before = evaluate_lane(s, trainer->policy());
    double max_lambda = 0.0;
    trainer->on_iteration([&](std::int64_t, const UpdateDiagnostics& d) {
      for (const auto& [name, value] : d.extra)
        if (name == "lagrange_multiplier") max_lambda = std::max(max_lambda, value);
    });
    trainer->run(nullptr);
    const auto after = evaluate_lane(s, trainer->policy());
    std::printf("%s: return %.2f -> %.2f, departures %ld -> %ld of 20, max lambda %.3f\n", algo.c_str(),
                before.mean_return, after.mean_return, static_cast<long>(before.departures),
                static_cast<long>(after.departures), max_lambda);
    EXPECT_GT(after.mean_return, -20.0);
    EXPECT_GT(after.mean_return, before.mean_return + 20.0);
    EXPECT_EQ(after.departures, 0);
    if (algo != "trpo") {
      EXPECT_GT(max_lambda, 0.5);
    }
  }
}

}  // namespace
}  // namespace kerb::algorithms
