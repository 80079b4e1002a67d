// Several constraints in CPO, Parallel CPO and the Lagrangian methods: the step against the
// m-constraint solver on quantities computed here from the pooled samples, an inactive second
// constraint changing nothing, Parallel CPO's joint feasibility test, one multiplier per constraint,
// and the trainer's constraints from a config.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "kerb/algorithms/conjugate_gradient.hpp"
#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/cpo_multi_step.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "sample_batches.hpp"

namespace kerb::algorithms {
namespace {

using test_support::extra;

// Four learners' samples with two risks: the first risk prefers actions below the mean (against the
// reward), the second a mix of that and its own direction (advantage z^2 - 1: away from the mean).
struct TwoRisks : test_support::SampleBatches {
  TwoRisks(const std::vector<double>& first, const std::vector<double>& second)
      : SampleBatches(first, 16, -2.0, 0.5) {
    sim::Rng rng(5, 0);
    for (std::size_t i = 0; i < batches.size(); ++i) {
      LearnerBatch& b = batches[i];
      const agents::SampleSet& s = sets[i];
      Eigen::VectorXd second_adv(s.size());
      for (Eigen::Index t = 0; t < s.size(); ++t) {
        const double z = (s.actions(0, t) - s.old_mean(0, t)) / s.old_std(0, t);
        second_adv(t) = -0.5 * z + (z * z - 1.0) + 0.2 * rng.normal();
      }
      b.risk_advantages.push_back(second_adv);
      b.risk_estimates.conservativeResize(2);
      b.risk_estimates(1) = second[i];
    }
  }
};

const Constraints kTwo{{"risk", "second"}, {1.0, 0.5}};

// The pooled quantities by hand (every sample, risk advantages centred over the pool, reward
// advantages standardized, the full Fisher with CpoConfig's damping) and the step they give.
struct ByHand {
  Eigen::VectorXd g, x_g;
  std::vector<Eigen::VectorXd> b, p;
  MultiLinearizedProblem problem;
};

ByHand by_hand(const TwoRisks& f, const CpoConfig& config, const Eigen::VectorXd& c) {
  const Eigen::Index n = 64;
  Eigen::MatrixXd states(2, n), actions(1, n);
  Eigen::VectorXd adv(n);
  std::vector<Eigen::VectorXd> risk(2, Eigen::VectorXd(n));
  for (int i = 0; i < 4; ++i) {
    states.middleCols(16 * i, 16) = f.sets[static_cast<std::size_t>(i)].observations;
    actions.middleCols(16 * i, 16) = f.sets[static_cast<std::size_t>(i)].actions;
    adv.segment(16 * i, 16) = f.batches[static_cast<std::size_t>(i)].advantages;
    for (std::size_t k = 0; k < 2; ++k) risk[k].segment(16 * i, 16) = f.batches[static_cast<std::size_t>(i)].risk_advantages[k];
  }
  standardize(adv, adv);
  ByHand h;
  agents::PolicyWorkspace ws;
  h.g = Eigen::VectorXd::Zero(f.policy.param_count());
  f.policy.log_prob_gradient(states, actions, adv / static_cast<double>(n), ws, h.g);
  CgWorkspace cg;
  auto fisher = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
    f.policy.fisher_vector_product(states, v, config.damping, ws, out);
  };
  conjugate_gradient(fisher, h.g, config.cg_iterations, config.cg_tolerance, h.x_g, cg);
  h.b.resize(2);
  h.p.resize(2);
  for (std::size_t k = 0; k < 2; ++k) {
    risk[k].array() -= risk[k].mean();
    h.b[k] = Eigen::VectorXd::Zero(f.policy.param_count());
    f.policy.log_prob_gradient(states, actions, risk[k] / static_cast<double>(n), ws, h.b[k]);
    conjugate_gradient(fisher, h.b[k], config.cg_iterations, config.cg_tolerance, h.p[k], cg);
  }
  h.problem.q = h.g.dot(h.x_g);
  h.problem.r = Eigen::Vector2d(h.g.dot(h.p[0]), h.g.dot(h.p[1]));
  h.problem.S.resize(2, 2);
  for (int j = 0; j < 2; ++j)
    for (int k = 0; k < 2; ++k) h.problem.S(j, k) = h.b[static_cast<std::size_t>(j)].dot(h.p[static_cast<std::size_t>(k)]);
  h.problem.S = (0.5 * (h.problem.S + h.problem.S.transpose())).eval();
  h.problem.c = c;
  h.problem.delta = config.max_kl;
  return h;
}

CpoConfig exact_config() {
  CpoConfig config;
  config.cg_iterations = 400;  // CG to convergence, so that the pool's and the test's solves agree
  config.cg_tolerance = 1e-13;
  return config;
}

// Each case of the two-constraint step (both satisfied, one or both binding, infeasible): CPO's
// diagnostics are the quantities computed here, its case and multipliers the solver's on them, and
// the parameters move by the accepted fraction of the solver's step.
TEST(CpoWithTwoConstraints, StepIsTheSolversOnThePooledQuantities) {
  struct Case {
    double first, second;  // every learner's J_risk of each constraint
  };
  const CpoConfig config = exact_config();
  for (const Case k : {Case{0.2, 0.1}, Case{0.99, 0.1}, Case{0.2, 0.499}, Case{0.99, 0.499}, Case{1.5, 0.1},
                       Case{50.0, 40.0}}) {
    TwoRisks f({k.first, k.first, k.first, k.first}, {k.second, k.second, k.second, k.second});
    agents::GaussianPolicy policy = f.policy;
    Cpo cpo(config, kTwo);
    sim::Rng rng(1, 0);
    const UpdateDiagnostics d = cpo.update(f.batches, policy, rng);
    SCOPED_TRACE("J " + std::to_string(k.first) + ", " + std::to_string(k.second) + ": " + d.note);
    const Eigen::Vector2d c(k.first - 1.0, k.second - 0.5);
    const ByHand h = by_hand(f, config, c);
    EXPECT_NEAR(extra(d, "c"), c(0), 1e-12);
    EXPECT_NEAR(extra(d, "c_second"), c(1), 1e-12);
    EXPECT_NEAR(extra(d, "q"), h.problem.q, 1e-8 * h.problem.q);
    EXPECT_NEAR(extra(d, "r"), h.problem.r(0), 1e-8 * h.problem.r.norm());
    EXPECT_NEAR(extra(d, "r_second"), h.problem.r(1), 1e-8 * h.problem.r.norm());
    EXPECT_NEAR(extra(d, "s"), h.problem.S(0, 0), 1e-8 * h.problem.S.norm());
    EXPECT_NEAR(extra(d, "s_second"), h.problem.S(1, 1), 1e-8 * h.problem.S.norm());
    const MultiLinearizedStep step = solve_linearized_step(h.problem);
    EXPECT_EQ(extra(d, "case"), static_cast<double>(static_cast<int>(step.cpo_case)));
    EXPECT_NEAR(extra(d, "nu"), step.nu(0), 1e-6 * (1.0 + step.nu.norm()));
    EXPECT_NEAR(extra(d, "nu_second"), step.nu(1), 1e-6 * (1.0 + step.nu.norm()));
    ASSERT_TRUE(step.moves());
    const double fraction = extra(d, "line_search_fraction");
    ASSERT_GT(fraction, 0.0);
    const Eigen::VectorXd x = step.coef_g * h.x_g + step.coef_b(0) * h.p[0] + step.coef_b(1) * h.p[1];
    EXPECT_LT((policy.params() - (f.policy.params() + fraction * x)).norm(), 1e-6 * x.norm());
    // What the line search accepted: the trust region, and each risk surrogate within max(-c_i, 0).
    EXPECT_LE(d.kl, config.max_kl);
    EXPECT_LE(extra(d, "risk_surrogate_change"), std::max(-c(0), 0.0));
    EXPECT_LE(extra(d, "risk_surrogate_change_second"), std::max(-c(1), 0.0));
  }
}

// A second constraint far from its limit changes nothing: the step is the single-constraint one.
TEST(CpoWithTwoConstraints, AnInactiveSecondConstraintLeavesTheStep) {
  for (const double first : {0.2, 0.99, 1.5}) {
    TwoRisks f({first, first, first, first}, {0.0, 0.0, 0.0, 0.0});
    std::vector<LearnerBatch> one = f.batches;
    for (LearnerBatch& b : one) {
      b.risk_advantages.resize(1);
      b.risk_estimates.conservativeResize(1);
    }
    agents::GaussianPolicy single = f.policy, two = f.policy;
    sim::Rng rng(1, 0);
    const UpdateDiagnostics d1 = Cpo(CpoConfig{}, 1.0).update(one, single, rng);
    const UpdateDiagnostics d2 = Cpo(CpoConfig{}, Constraints{{"risk", "second"}, {1.0, 1e6}}).update(f.batches, two, rng);
    EXPECT_EQ(extra(d1, "case"), extra(d2, "case")) << first;
    EXPECT_EQ(extra(d2, "nu_second"), 0.0);
    EXPECT_LT((two.params() - single.params()).norm(), 1e-7 * (single.params() - f.policy.params()).norm()) << first;
  }
}

// Parallel CPO's test is joint: a learner whose first constraint is feasible but whose second is
// not, by far, is left out, and the step is CPO's on the other three.
TEST(PcpoWithTwoConstraints, LeavesOutALearnerInfeasibleInAnyConstraint) {
  TwoRisks f({0.2, 0.5, 0.2, 0.1}, {0.1, 0.1, 1e4, 0.1});
  agents::GaussianPolicy pcpo_policy = f.policy, cpo_policy = f.policy;
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = Pcpo(CpoConfig{}, kTwo).update(f.batches, pcpo_policy, rng);
  EXPECT_EQ(extra(d, "feasible_learners"), 3.0);
  EXPECT_NEAR(extra(d, "c_2_second"), 1e4 - 0.5, 1e-9);
  const std::vector<LearnerBatch> others{f.batches[0], f.batches[1], f.batches[3]};
  Cpo(CpoConfig{}, kTwo).update(others, cpo_policy, rng);
  EXPECT_EQ(pcpo_policy.params(), cpo_policy.params());
  // With one constraint (the first alone) the same learner is feasible: all four take part.
  std::vector<LearnerBatch> first_only = f.batches;
  for (LearnerBatch& b : first_only) {
    b.risk_advantages.resize(1);
    b.risk_estimates.conservativeResize(1);
  }
  agents::GaussianPolicy single = f.policy;
  EXPECT_EQ(extra(Pcpo(CpoConfig{}, 1.0).update(first_only, single, rng), "feasible_learners"), 4.0);
}

// No learner feasible: the planned recovery on every sample, -sqrt(2 delta / s_v) H^-1 (b_1 + b_2) when
// both constraints are violated in the pool, and along b_2 alone when only the second is.
TEST(PcpoWithTwoConstraints, RecoveryLowersTheViolatedConstraints) {
  const CpoConfig config = exact_config();
  for (const double first : {50.0, 0.0}) {
    TwoRisks f({first, first, first, first}, {40.0, 40.0, 40.0, 40.0});
    agents::GaussianPolicy policy = f.policy;
    sim::Rng rng(1, 0);
    const UpdateDiagnostics d = Pcpo(config, kTwo).update(f.batches, policy, rng);
    SCOPED_TRACE(first);
    EXPECT_EQ(extra(d, "feasible_learners"), 0.0);
    EXPECT_EQ(extra(d, "case"), static_cast<double>(static_cast<int>(CpoCase::kRecovery)));
    const Eigen::Vector2d c(first - 1.0, 40.0 - 0.5);
    const ByHand h = by_hand(f, config, c);
    const Eigen::Vector2d v(c(0) > 0.0 ? 1.0 : 0.0, 1.0);
    const double s_v = v.dot(h.problem.S * v);
    const Eigen::VectorXd x = -std::sqrt(2.0 * config.max_kl / s_v) * (v(0) * h.p[0] + v(1) * h.p[1]);
    const double fraction = extra(d, "line_search_fraction");
    ASSERT_GT(fraction, 0.0) << d.note;
    EXPECT_LT((policy.params() - (f.policy.params() + fraction * x)).norm(), 1e-6 * x.norm());
    EXPECT_LT(extra(d, "risk_surrogate_change_second"), 0.0);
  }
}

// One multiplier per constraint: each moves with its own J_risk, the penalized advantage is
// (A - lambda_1 A_1 - lambda_2 A_2) / (1 + lambda_1 + lambda_2), and the state round-trips with the
// second constraint's entries suffixed.
TEST(LagrangianWithTwoConstraints, OneMultiplierPerConstraint) {
  LagrangianConfig lc;
  lc.learning_rate = 0.1;
  RiskPenalty penalty(multipliers_for(kTwo, [&](double limit) { return std::make_unique<LagrangeMultiplier>(lc, limit); }),
                      kTwo);
  Eigen::VectorXd a(4);
  a << 1.0, -1.0, 0.5, -0.5;
  std::vector<Eigen::VectorXd> risks(2, Eigen::VectorXd(4));
  risks[0] << 10.0, 30.0, 10.0, 30.0;  // standardized: -1, 1, -1, 1
  risks[1] << 5.0, 5.0, 7.0, 7.0;      // standardized: -1, -1, 1, 1
  const Eigen::Vector2d j(3.0, 2.5);   // errors 2 and 2: lambda_1 = lambda_2 = 0.2 after one update
  penalty.apply(j, a, risks);
  EXPECT_NEAR(a(0), (1.0 + 0.2 + 0.2) / 1.4, 1e-6);
  EXPECT_NEAR(a(1), (-1.0 - 0.2 + 0.2) / 1.4, 1e-6);
  EXPECT_NEAR(a(2), (0.5 + 0.2 - 0.2) / 1.4, 1e-6);
  EXPECT_NEAR(a(3), (-0.5 - 0.2 - 0.2) / 1.4, 1e-6);
  std::vector<std::pair<std::string, double>> diagnostics;
  penalty.append_diagnostics(diagnostics);
  ASSERT_EQ(diagnostics.size(), 4u);
  EXPECT_EQ(diagnostics[2].first, "lagrange_multiplier_second");
  EXPECT_NEAR(diagnostics[2].second, 0.2, 1e-12);
  EXPECT_EQ(diagnostics[3].first, "j_risk_second");
  const AlgorithmState state = penalty.state();
  ASSERT_EQ(state.size(), 2u);
  EXPECT_EQ(state[0].first, "lagrangian.lambda");
  EXPECT_EQ(state[1].first, "lagrangian.lambda_second");
  // A fresh penalty restored from the state moves on exactly as the first.
  RiskPenalty copy(multipliers_for(kTwo, [&](double limit) { return std::make_unique<LagrangeMultiplier>(lc, limit); }),
                   kTwo);
  copy.restore(state, "ppo-lag");
  Eigen::VectorXd a1 = Eigen::VectorXd::Ones(4), a2 = a1;
  penalty.apply(Eigen::Vector2d(0.0, 10.0), a1, risks);
  copy.apply(Eigen::Vector2d(0.0, 10.0), a2, risks);
  EXPECT_EQ(a1, a2);
  EXPECT_EQ(penalty.state(), copy.state());
  EXPECT_NEAR(penalty.multiplier(0).value(), 0.1, 1e-12);  // 0.2 + 0.1 (0 - 1)
  EXPECT_NEAR(penalty.multiplier(1).value(), 1.15, 1e-12);  // 0.2 + 0.1 (10 - 0.5)
  AlgorithmState unknown = state;
  unknown.emplace_back("lagrangian.lambda_third", std::vector<double>{0.0});
  EXPECT_THROW(copy.restore(unknown, "ppo-lag"), std::invalid_argument);
  // Samples with another number of risks than constraints are refused.
  EXPECT_THROW(penalty.apply(Eigen::VectorXd::Zero(1), a1, std::span<const Eigen::VectorXd>(risks.data(), 1)),
               std::invalid_argument);
}

// CPO refuses samples whose number of risks differs from its constraints'.
TEST(CpoWithTwoConstraints, RefusesSamplesWithAnotherNumberOfRisks) {
  test_support::SampleBatches f({0.2, 0.5, 0.9, 0.1}, 16, -2.0, 0.5);
  agents::GaussianPolicy policy = f.policy;
  sim::Rng rng(1, 0);
  Cpo cpo(CpoConfig{}, kTwo);
  EXPECT_THROW(cpo.update(f.batches, policy, rng), std::invalid_argument);
  EXPECT_THROW(Cpo(CpoConfig{}, Constraints{{"risk", "second"}, {1.0}}), std::invalid_argument);
  EXPECT_THROW(Cpo(CpoConfig{}, Constraints{{"risk"}, {std::numeric_limits<double>::infinity()}}),
               std::invalid_argument);
}

// The constraints of a training: the task's risks, the first limited by train.risk_limit, each
// further one by train.risk_limit_<name>; a missing or unknown limit is an error naming the key.
TEST(TrainerConstraints, ComeFromTheRiskNamesAndTheLimits) {
  sim::Config config;
  config.set_override("train.risk_limit=2");
  config.set_override("train.risk_limit_lateral_acceleration=0.25");
  const TrainerConfig train = load_trainer_config(config);
  const Constraints c = constraints_of(train, {"lane_departure", "lateral_acceleration"});
  EXPECT_EQ(c.names, (std::vector<std::string>{"lane_departure", "lateral_acceleration"}));
  EXPECT_EQ(c.limits, (std::vector<double>{2.0, 0.25}));
  EXPECT_EQ(c.suffix(0), "");
  EXPECT_EQ(c.suffix(1), "_lateral_acceleration");
  EXPECT_NO_THROW(config.check_all_used());
  auto message = [&](const std::vector<std::string>& names) {
    try {
      constraints_of(train, names);
    } catch (const sim::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({"lane_departure"}).find("train.risk_limit_lateral_acceleration: the task has no further risk"),
            std::string::npos);
  EXPECT_NE(message({"lane_departure", "lateral_acceleration", "yaw"}).find("train.risk_limit_yaw: missing"),
            std::string::npos);
  sim::Config bad;
  bad.set_override("train.risk_limit_yaw=\"high\"");
  EXPECT_THROW(load_trainer_config(bad), sim::ConfigError);
}

}  // namespace
}  // namespace kerb::algorithms
