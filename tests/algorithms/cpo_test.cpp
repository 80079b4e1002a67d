// CPO and Parallel CPO: conjugate gradient against a direct solve, Parallel CPO's selection of
// learners against CPO on hand-picked learners, the recovery direction, and learning on lane keeping.
#include "kerb/algorithms/cpo.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "kerb/algorithms/conjugate_gradient.hpp"
#include "sample_batches.hpp"
#include "training_setup.hpp"

namespace kerb::algorithms {
namespace {

using test_support::extra;

Eigen::MatrixXd random_spd(int n, sim::Rng& rng, double condition) {
  Eigen::MatrixXd m(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) m(i, j) = rng.normal();
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(m);
  const Eigen::MatrixXd q = qr.householderQ();
  Eigen::VectorXd eig(n);
  for (int i = 0; i < n; ++i) eig(i) = std::pow(condition, static_cast<double>(i) / (n - 1));
  return q * eig.asDiagonal() * q.transpose();
}

// With n iterations in exact arithmetic CG solves an n x n system; in floating point it matches a
// Cholesky solve to near rounding for a well-conditioned matrix, and its early stop honours the tolerance.
TEST(ConjugateGradient, MatchesADirectSolve) {
  sim::Rng rng(3, 0);
  for (const double condition : {1.0, 10.0, 1e3}) {
    const Eigen::MatrixXd a = random_spd(30, rng, condition);
    Eigen::VectorXd b(30);
    for (int i = 0; i < 30; ++i) b(i) = rng.normal();
    const Eigen::VectorXd direct = a.llt().solve(b);
    CgWorkspace ws;
    Eigen::VectorXd x;
    auto apply = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) { out = a * v; };
    const CgResult r = conjugate_gradient(apply, b, 200, 1e-13, x, ws);
    EXPECT_TRUE(r.finite);
    EXPECT_LT((x - direct).norm(), 1e-9 * direct.norm()) << "condition " << condition;
    EXPECT_LE(r.residual_norm, 1e-13 * b.norm());
    // A loose tolerance stops early, and the residual it reports is the true one.
    const CgResult loose = conjugate_gradient(apply, b, 200, 1e-2, x, ws);
    if (condition > 1.0) {
      EXPECT_LT(loose.iterations, r.iterations);  // the identity takes one either way
    }
    EXPECT_NEAR(loose.residual_norm, (b - a * x).norm(), 1e-9 * b.norm());
    EXPECT_LE(loose.residual_norm, 1e-2 * b.norm());
  }
}

// The A-norm error of CG's iterates never grows (CG minimizes it over growing Krylov spaces).
TEST(ConjugateGradient, ErrorInTheMatrixNormDecreasesWithIterations) {
  sim::Rng rng(4, 0);
  const Eigen::MatrixXd a = random_spd(40, rng, 1e4);
  Eigen::VectorXd b(40);
  for (int i = 0; i < 40; ++i) b(i) = rng.normal();
  const Eigen::VectorXd direct = a.llt().solve(b);
  CgWorkspace ws;
  Eigen::VectorXd x;
  auto apply = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) { out = a * v; };
  double previous = std::numeric_limits<double>::infinity();
  for (int k = 1; k <= 25; ++k) {
    conjugate_gradient(apply, b, k, 0.0, x, ws);
    const Eigen::VectorXd e = x - direct;
    const double error = std::sqrt(e.dot(a * e));
    EXPECT_LE(error, previous * (1 + 1e-12)) << "iteration " << k;
    previous = error;
  }
}

// A non-positive-definite operator is reported, not divided by.
TEST(ConjugateGradient, StopsOnNonPositiveCurvature) {
  Eigen::MatrixXd a = Eigen::MatrixXd::Identity(3, 3);
  a(1, 1) = -1.0;
  CgWorkspace ws;
  Eigen::VectorXd x;
  const CgResult r = conjugate_gradient([&](const Eigen::VectorXd& v, Eigen::VectorXd& out) { out = a * v; },
                                        Eigen::Vector3d(0.0, 1.0, 0.0), 10, 0.0, x, ws);
  EXPECT_TRUE(r.finite);
  EXPECT_EQ(r.iterations, 1);
  EXPECT_TRUE(x.isZero());
}

// Four learners' sample sets drawn from a small policy, with risk estimates chosen per test. Reward
// prefers actions above the mean, risk actions below it: the two gradients conflict.
struct Fixture : test_support::SampleBatches {
  explicit Fixture(const std::vector<double>& risk_estimates, Eigen::Index steps = 16)
      : SampleBatches(risk_estimates, steps, -2.0, 0.5) {}
};

constexpr double kLimit = 1.0;

// With every learner feasible Parallel CPO takes exactly CPO's step on the pooled samples.
TEST(Pcpo, WithEveryLearnerFeasibleTakesCposStep) {
  Fixture f({0.2, 0.5, 0.9, 0.1});
  agents::GaussianPolicy cpo_policy = f.policy, pcpo_policy = f.policy;
  Cpo cpo(CpoConfig{}, kLimit);
  Pcpo pcpo(CpoConfig{}, kLimit);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics dc = cpo.update(f.batches, cpo_policy, rng);
  const UpdateDiagnostics dp = pcpo.update(f.batches, pcpo_policy, rng);
  EXPECT_EQ(extra(dp, "feasible_learners"), 4.0);
  EXPECT_TRUE(dc.policy_changed);
  EXPECT_EQ(cpo_policy.params(), pcpo_policy.params());
  EXPECT_NE(cpo_policy.params(), f.policy.params());
  for (int i = 0; i < 4; ++i) EXPECT_GT(extra(dp, "s_" + std::to_string(i)), 0.0);
}

// A learner whose own problem is infeasible (c_i > 0 and c_i^2 / s_i > 2 delta) is left out: Parallel
// CPO's step is CPO's on the other three learners' samples.
TEST(Pcpo, ExcludesAnInfeasibleLearner) {
  Fixture f({0.2, 0.5, 1e4, 0.1});
  agents::GaussianPolicy pcpo_policy = f.policy, cpo_policy = f.policy;
  Pcpo pcpo(CpoConfig{}, kLimit);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics dp = pcpo.update(f.batches, pcpo_policy, rng);
  EXPECT_EQ(extra(dp, "feasible_learners"), 3.0);
  const double c2 = extra(dp, "c_2"), s2 = extra(dp, "s_2");
  EXPECT_GT(c2 * c2 / s2, 2.0 * CpoConfig{}.max_kl);
  const std::vector<LearnerBatch> others{f.batches[0], f.batches[1], f.batches[3]};
  Cpo cpo(CpoConfig{}, kLimit);
  cpo.update(others, cpo_policy, rng);
  EXPECT_EQ(pcpo_policy.params(), cpo_policy.params());
  // Plain CPO on all four would have pooled the infeasible learner in: a different step.
  agents::GaussianPolicy all = f.policy;
  cpo.update(f.batches, all, rng);
  EXPECT_NE(all.params(), pcpo_policy.params());
}

// With no learner feasible, the step is the recovery direction -(H^-1 b) on all samples, of length
// sqrt(2 delta / s) times the accepted line-search fraction.
TEST(Pcpo, WithNoLearnerFeasibleTakesTheRecoveryStep) {
  Fixture f({1e4, 2e4, 3e4, 4e4});
  agents::GaussianPolicy policy = f.policy;
  const CpoConfig config;
  Pcpo pcpo(config, kLimit);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = pcpo.update(f.batches, policy, rng);
  EXPECT_EQ(extra(d, "feasible_learners"), 0.0);
  EXPECT_EQ(extra(d, "case"), static_cast<double>(CpoCase::kRecovery));
  ASSERT_TRUE(d.policy_changed) << d.note;
  // The recovery direction, computed here from the pooled samples with the test's own centring.
  Eigen::MatrixXd states(2, 64), actions(1, 64);
  Eigen::VectorXd risk_adv(64);
  for (int i = 0; i < 4; ++i) {
    states.middleCols(16 * i, 16) = f.sets[i].observations;
    actions.middleCols(16 * i, 16) = f.sets[i].actions;
    risk_adv.segment(16 * i, 16) = f.batches[i].risk_advantages[0];
  }
  risk_adv.array() -= risk_adv.mean();
  agents::PolicyWorkspace ws;
  Eigen::VectorXd b = Eigen::VectorXd::Zero(f.policy.param_count());
  f.policy.log_prob_gradient(states, actions, risk_adv / 64.0, ws, b);
  // The algorithm's products, in its arithmetic: the pool's 64 samples are one chunk, whose product
  // through the Jacobian factors of one forward pass the damping is added to. Rounding matters: 15 CG
  // iterations on this Fisher (damping 0.1) turn a last-bit difference in the products into ~1e-4 in s
  // (forward-mode products here would differ by 1.5e-4), so the reference follows the same sums.
  f.policy.forward(states, ws);
  Eigen::VectorXd product(f.policy.param_count());
  CgWorkspace cg;
  Eigen::VectorXd p;
  conjugate_gradient(
      [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
        f.policy.fisher_vector_product_after_forward(v, 0.0, ws, product);
        out = config.damping * v;
        out.noalias() += 1.0 * product;
      },
      b, config.cg_iterations, config.cg_tolerance, p, cg);
  const double s = b.dot(p);
  EXPECT_NEAR(extra(d, "s"), s, 1e-12 * s);
  const Eigen::VectorXd expected = -extra(d, "line_search_fraction") * std::sqrt(2.0 * config.max_kl / s) * p;
  const Eigen::VectorXd taken = policy.params() - f.policy.params();
  // (1e-10: the step is read back as new minus old parameters, which rounds at the parameters' scale.)
  EXPECT_LT((taken - expected).norm(), 1e-10 * expected.norm())
      << "fraction " << extra(d, "line_search_fraction") << " |taken| " << taken.norm() << " |p| "
      << p.norm();
  EXPECT_LT(extra(d, "risk_surrogate_change"), 0.0);  // it lowers the risk surrogate
}

// q = g^T H^-1 g, r = g^T H^-1 b and s = b^T H^-1 b, H the policy's Fisher on `fisher_states` plus
// the damping, by CG run to convergence here, against an update's diagnostics (1e-9 relative: the
// update's config must run CG to convergence too).
void expect_dual_quantities(const UpdateDiagnostics& d, const agents::GaussianPolicy& policy,
                            const Eigen::MatrixXd& fisher_states, const Eigen::VectorXd& g,
                            const Eigen::VectorXd& b, const CpoConfig& config) {
  agents::PolicyWorkspace ws;
  CgWorkspace cg;
  Eigen::VectorXd x_g, p;
  auto fisher = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
    policy.fisher_vector_product(fisher_states, v, config.damping, ws, out);
  };
  conjugate_gradient(fisher, g, config.cg_iterations, config.cg_tolerance, x_g, cg);
  conjugate_gradient(fisher, b, config.cg_iterations, config.cg_tolerance, p, cg);
  EXPECT_NEAR(extra(d, "q"), g.dot(x_g), 1e-9 * g.dot(x_g));
  EXPECT_NEAR(extra(d, "s"), b.dot(p), 1e-9 * b.dot(p));
  EXPECT_NEAR(extra(d, "r"), g.dot(p), 1e-9 * std::abs(g.dot(p)));
}

// The readings of Parallel CPO's rule (PcpoRule), each against what it claims to compute.

// constraint_from_all: the paper's step on the feasible learners' samples, with c from all learners:
// CPO on the three feasible learners whose risk estimates all say every learner's J_risk.
TEST(Pcpo, ConstraintFromAllTakesTheFeasibleStepWithEveryLearnersConstraintValue) {
  Fixture f({0.2, 0.5, 1e4, 0.1});
  agents::GaussianPolicy policy = f.policy, expected = f.policy;
  Pcpo pcpo(CpoConfig{}, kLimit, PcpoRule::kConstraintFromAll);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = pcpo.update(f.batches, policy, rng);
  const double j_all = (0.2 + 0.5 + 1e4 + 0.1) / 4.0;
  EXPECT_EQ(extra(d, "feasible_learners"), 3.0);
  EXPECT_NEAR(extra(d, "c"), j_all - kLimit, 1e-9);
  EXPECT_NEAR(extra(d, "c_all"), j_all - kLimit, 1e-9);
  std::vector<LearnerBatch> others{f.batches[0], f.batches[1], f.batches[3]};
  for (LearnerBatch& b : others) b.risk_estimates(0) = j_all;
  Cpo cpo(CpoConfig{}, kLimit);
  const UpdateDiagnostics dc = cpo.update(others, expected, rng);
  EXPECT_EQ(extra(d, "case"), extra(dc, "case"));
  EXPECT_LT((policy.params() - expected.params()).norm(),
            1e-9 * (expected.params() - f.policy.params()).norm());
  // The paper's rule on the same learners sees only their own, feasible, risk: another step.
  agents::GaussianPolicy paper = f.policy;
  Pcpo(CpoConfig{}, kLimit).update(f.batches, paper, rng);
  EXPECT_GT((paper.params() - policy.params()).norm(), 1e-6 * (paper.params() - f.policy.params()).norm());
}

// risk_from_all: g from the feasible learners' samples (advantages standardized over them), b, s
// and the Fisher from every learner's: q, r and s as computed here by hand.
TEST(Pcpo, RiskFromAllTakesTheRewardFromTheFeasibleAndTheRiskFromEveryLearner) {
  Fixture f({0.2, 0.5, 1e4, 0.1});
  agents::GaussianPolicy policy = f.policy;
  CpoConfig config;  // CG run to convergence, so that the two sums' rounding stays small
  config.cg_iterations = 200;
  config.cg_tolerance = 1e-14;
  Pcpo pcpo(config, kLimit, PcpoRule::kRiskFromAll);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = pcpo.update(f.batches, policy, rng);
  EXPECT_EQ(extra(d, "feasible_learners"), 3.0);
  EXPECT_NEAR(extra(d, "c"), (0.2 + 0.5 + 1e4 + 0.1) / 4.0 - kLimit, 1e-9);
  Eigen::MatrixXd states(2, 64), actions(1, 64), reward_states(2, 48), reward_actions(1, 48);
  Eigen::VectorXd risk_adv(64), adv(48);
  for (int i = 0, r = 0; i < 4; ++i) {
    states.middleCols(16 * i, 16) = f.sets[i].observations;
    actions.middleCols(16 * i, 16) = f.sets[i].actions;
    risk_adv.segment(16 * i, 16) = f.batches[i].risk_advantages[0];
    if (i == 2) continue;  // the infeasible learner gives no reward samples
    reward_states.middleCols(16 * r, 16) = f.sets[i].observations;
    reward_actions.middleCols(16 * r, 16) = f.sets[i].actions;
    adv.segment(16 * r, 16) = f.batches[i].advantages;
    ++r;
  }
  risk_adv.array() -= risk_adv.mean();
  const double mean = adv.mean(), sd = std::sqrt((adv.array() - mean).square().mean());
  adv = (adv.array() - mean) / (sd + 1e-8);
  agents::PolicyWorkspace ws;
  Eigen::VectorXd b = Eigen::VectorXd::Zero(f.policy.param_count()), g = b;
  f.policy.log_prob_gradient(states, actions, risk_adv / 64.0, ws, b);
  f.policy.log_prob_gradient(reward_states, reward_actions, adv / 48.0, ws, g);
  expect_dual_quantities(d, f.policy, states, g, b, config);
}

// recovery_from_all: a feasible learner does not save an infeasible pool. When every learner's
// pooled problem is infeasible the step is the recovery on all samples (the paper's step with no
// learner feasible); when it is feasible, the paper's step.
TEST(Pcpo, RecoveryFromAllRecoversWheneverTheWholePoolIsInfeasible) {
  Fixture mixed({0.2, 1e4, 1e4, 1e4});
  agents::GaussianPolicy policy = mixed.policy, paper = mixed.policy;
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d =
      Pcpo(CpoConfig{}, kLimit, PcpoRule::kRecoveryFromAll).update(mixed.batches, policy, rng);
  EXPECT_EQ(extra(d, "feasible_learners"), 1.0);
  EXPECT_EQ(extra(d, "case"), static_cast<double>(CpoCase::kRecovery));
  // The same samples with no learner feasible: the paper's recovery, the same step.
  Fixture none({1e4, 1e4, 1e4, 1e4});
  agents::GaussianPolicy recovery = none.policy;
  Pcpo(CpoConfig{}, kLimit).update(none.batches, recovery, rng);
  EXPECT_EQ(policy.params(), recovery.params());
  // The paper's rule steps on learner 1's samples alone instead.
  const UpdateDiagnostics dp = Pcpo(CpoConfig{}, kLimit).update(mixed.batches, paper, rng);
  EXPECT_NE(extra(dp, "case"), static_cast<double>(CpoCase::kRecovery));
  // Everything feasible: exactly the paper's step.
  Fixture feasible({0.2, 0.5, 0.9, 0.1});
  agents::GaussianPolicy a = feasible.policy, b = feasible.policy;
  Pcpo(CpoConfig{}, kLimit, PcpoRule::kRecoveryFromAll).update(feasible.batches, a, rng);
  Pcpo(CpoConfig{}, kLimit).update(feasible.batches, b, rng);
  EXPECT_EQ(a.params(), b.params());
}

// cpo.fisher_fraction: the Fisher-vector products on every k-th sample of the pool, the gradients on
// all of them: q, r and s as computed here by hand with that Fisher.
TEST(Cpo, FisherFractionSubsamplesOnlyTheFisher) {
  Fixture f({0.2, 0.5, 0.9, 0.1});
  agents::GaussianPolicy policy = f.policy;
  CpoConfig config;
  config.cg_iterations = 200;  // to convergence: the two sums' rounding stays small
  config.cg_tolerance = 1e-14;
  config.fisher_fraction = 0.25;  // every 4th sample
  Cpo cpo(config, kLimit);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = cpo.update(f.batches, policy, rng);
  Eigen::MatrixXd states(2, 64), actions(1, 64), fisher_states(2, 16);
  Eigen::VectorXd adv(64), risk_adv(64);
  for (int i = 0; i < 4; ++i) {
    states.middleCols(16 * i, 16) = f.sets[i].observations;
    actions.middleCols(16 * i, 16) = f.sets[i].actions;
    adv.segment(16 * i, 16) = f.batches[i].advantages;
    risk_adv.segment(16 * i, 16) = f.batches[i].risk_advantages[0];
  }
  for (int j = 0; j < 16; ++j) fisher_states.col(j) = states.col(4 * j);
  const double mean = adv.mean(), sd = std::sqrt((adv.array() - mean).square().mean());
  adv = (adv.array() - mean) / (sd + 1e-8);
  risk_adv.array() -= risk_adv.mean();
  agents::PolicyWorkspace ws;
  Eigen::VectorXd g = Eigen::VectorXd::Zero(f.policy.param_count()), b = g;
  f.policy.log_prob_gradient(states, actions, adv / 64.0, ws, g);
  f.policy.log_prob_gradient(states, actions, risk_adv / 64.0, ws, b);
  expect_dual_quantities(d, f.policy, fisher_states, g, b, config);
  // The whole pool's Fisher gives another s.
  CgWorkspace cg;
  Eigen::VectorXd p;
  conjugate_gradient(
      [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
        f.policy.fisher_vector_product(states, v, config.damping, ws, out);
      },
      b, config.cg_iterations, config.cg_tolerance, p, cg);
  EXPECT_GT(std::abs(extra(d, "s") - b.dot(p)), 1e-3 * b.dot(p));
  // Parallel CPO's feasibility tests subsample each learner's own samples alike: s_0 by hand.
  agents::GaussianPolicy pcpo_policy = f.policy;
  const UpdateDiagnostics dp = Pcpo(config, kLimit).update(f.batches, pcpo_policy, rng);
  Eigen::MatrixXd own_fisher(2, 4);
  for (int j = 0; j < 4; ++j) own_fisher.col(j) = f.sets[0].observations.col(4 * j);
  Eigen::VectorXd own_risk = f.batches[0].risk_advantages[0];
  own_risk.array() -= own_risk.mean();
  Eigen::VectorXd b0 = Eigen::VectorXd::Zero(f.policy.param_count()), p0;
  f.policy.log_prob_gradient(f.sets[0].observations, f.sets[0].actions, own_risk / 16.0, ws, b0);
  conjugate_gradient(
      [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
        f.policy.fisher_vector_product(own_fisher, v, config.damping, ws, out);
      },
      b0, config.cg_iterations, config.cg_tolerance, p0, cg);
  EXPECT_NEAR(extra(dp, "s_0"), b0.dot(p0), 1e-9 * b0.dot(p0));
  config.fisher_fraction = 0.0;
  EXPECT_THROW(Cpo(config, kLimit), std::invalid_argument);
}

// pcpo.rule names a reading; anything else is an error naming the key.
TEST(Pcpo, RuleIsReadFromTheConfig) {
  sim::Config config;
  EXPECT_EQ(load_pcpo_rule(config), PcpoRule::kPaper);
  config.set_override("pcpo.rule=risk_from_all");
  EXPECT_EQ(load_pcpo_rule(config), PcpoRule::kRiskFromAll);
  sim::Config bad;
  bad.set_override("pcpo.rule=feasible_only");
  EXPECT_THROW(load_pcpo_rule(bad), sim::ConfigError);
}

// CPO with a feasible pooled problem improves the reward surrogate within the trust region; the
// line search's acceptance conditions hold for what it accepted.
TEST(Cpo, AcceptedStepsRespectTheTrustRegionAndTheRiskBound) {
  for (const double risk : {0.2, 0.99, 1.01, 1.5, 50.0}) {
    Fixture f({risk, risk, risk, risk});
    agents::GaussianPolicy policy = f.policy;
    Cpo cpo(CpoConfig{}, kLimit);
    sim::Rng rng(1, 0);
    const UpdateDiagnostics d = cpo.update(f.batches, policy, rng);
    SCOPED_TRACE("risk " + std::to_string(risk) + ", case " + std::to_string(extra(d, "case")) + ", " +
                 d.note);
    ASSERT_TRUE(d.policy_changed);
    EXPECT_LE(d.kl, CpoConfig{}.max_kl);
    EXPECT_GT(d.kl, 0.0);
    const double c = risk - kLimit;
    EXPECT_LE(extra(d, "risk_surrogate_change"), std::max(-c, 0.0));
    if (c < 0) {
      EXPECT_GE(extra(d, "reward_surrogate_change"), 0.0);
    } else {
      EXPECT_LT(extra(d, "risk_surrogate_change"), 0.0);
    }
  }
}

// The pool's Fisher products and line search run by chunks of samples over the threads: the step is
// the same bit for bit with 1, 2 and 3 threads (4 learners x 300 samples: five chunks).
TEST(Cpo, StepDoesNotDependOnTheNumberOfThreads) {
  for (const bool parallel_learners : {false, true}) {
    Fixture f({0.5, 1.2, 0.9, 1.1}, 300);
    std::vector<Eigen::VectorXd> results;
    std::vector<std::vector<std::pair<std::string, double>>> extras;
    for (const int threads : {1, 2, 3}) {
      agents::GaussianPolicy policy = f.policy;
      agents::ThreadPool pool(threads);
      std::unique_ptr<Cpo> algo = parallel_learners ? std::make_unique<Pcpo>(CpoConfig{}, kLimit)
                                                    : std::make_unique<Cpo>(CpoConfig{}, kLimit);
      algo->set_thread_pool(&pool);
      sim::Rng rng(1, 0);
      const UpdateDiagnostics d = algo->update(f.batches, policy, rng);
      EXPECT_TRUE(d.policy_changed) << d.note;
      results.push_back(policy.params());
      extras.push_back(d.extra);
    }
    EXPECT_EQ(results[0], results[1]);
    EXPECT_EQ(results[0], results[2]);
    for (std::size_t k = 0; k < extras[0].size(); ++k) {
      if (std::isnan(extras[0][k].second)) continue;
      EXPECT_EQ(extras[0][k], extras[1][k]);
      EXPECT_EQ(extras[0][k], extras[2][k]);
    }
  }
}

// Single-precision networks perturb CPO's step only slightly: the same case, s within 5% and a step
// direction with a cosine above 0.98 to double precision's, and the float step still meets the line
// search's KL bound. (Measured: s 2.6% apart, cosine 0.992; 15 conjugate-gradient iterations on a
// Fisher matrix of condition ~1e4 magnify float's 1e-7 rounding of each product to that. The
// conjugate gradient and the dual stay in double: only the network passes round to float.)
TEST(Cpo, FloatNetworksGiveNearlyTheSameStep) {
  for (const double risk : {0.5, 1.02, 30.0}) {
    Fixture f({risk, risk, risk, risk}, 64);
    agents::GaussianPolicy in_double = f.policy, in_float = f.policy;
    in_float.set_precision(agents::Precision::kFloat);
    Cpo a(CpoConfig{}, kLimit), b(CpoConfig{}, kLimit);
    sim::Rng rng(1, 0);
    const UpdateDiagnostics dd = a.update(f.batches, in_double, rng);
    const UpdateDiagnostics df = b.update(f.batches, in_float, rng);
    SCOPED_TRACE("risk " + std::to_string(risk));
    EXPECT_EQ(extra(dd, "case"), extra(df, "case"));
    EXPECT_NEAR(extra(dd, "s"), extra(df, "s"), 0.05 * extra(dd, "s"));
    const Eigen::VectorXd sd = in_double.params() - f.policy.params(),
                          sf = in_float.params() - f.policy.params();
    ASSERT_GT(sd.norm(), 0.0);
    EXPECT_GT(sd.dot(sf) / (sd.norm() * sf.norm()), 0.98);
    EXPECT_TRUE(df.policy_changed);
    EXPECT_LE(df.kl, CpoConfig{}.max_kl);
  }
}

// Under the exact Fisher solve single-precision networks take double precision's step: one direct
// solve of the small Gram system does not magnify float's rounding as 15 conjugate-gradient
// iterations do (the test above). Measured on these problems: steps 1.0e-4 (damping 0.1) and 1.2e-5
// (damping 1, the presets') apart relative to the step, s 1e-5 and 2e-6; under CG 0.14 and 1e-3.
TEST(Cpo, FloatNetworksUnderTheExactSolveTakeTheDoubleStep) {
  for (const double damping : {0.1, 1.0}) {
    for (const double risk : {0.5, 1.02, 30.0}) {
      SCOPED_TRACE("damping " + std::to_string(damping) + ", risk " + std::to_string(risk));
      CpoConfig config;
      config.damping = damping;
      config.fisher_solve = FisherSolve::kExact;
      Fixture f({risk, risk, risk, risk}, 16);
      agents::GaussianPolicy in_double = f.policy, in_float = f.policy;
      in_float.set_precision(agents::Precision::kFloat);
      Cpo a(config, kLimit), b(config, kLimit);
      sim::Rng rng(1, 0);
      const UpdateDiagnostics dd = a.update(f.batches, in_double, rng);
      const UpdateDiagnostics df = b.update(f.batches, in_float, rng);
      EXPECT_EQ(extra(dd, "case"), extra(df, "case"));
      EXPECT_NEAR(extra(dd, "s"), extra(df, "s"), 1e-4 * std::abs(extra(dd, "s")));
      const Eigen::VectorXd sd = in_double.params() - f.policy.params(),
                            sf = in_float.params() - f.policy.params();
      ASSERT_GT(sd.norm(), 0.0);
      EXPECT_LT((sf - sd).norm(), 1e-3 * sd.norm());
      EXPECT_TRUE(df.policy_changed);
    }
  }
}

// The exact Fisher solve (cpo.fisher_solve = "exact") takes conjugate gradient's step once CG is run to
// convergence: the same case, s, per-learner s_i and step, for CPO and Parallel CPO, in each case of
// the step; its residuals are logged, its CG iterations are none.
TEST(Cpo, ExactFisherSolveTakesConvergedConjugateGradientsStep) {
  CpoConfig converged;
  converged.cg_iterations = 2000;
  converged.cg_tolerance = 1e-13;
  CpoConfig exact;
  exact.fisher_solve = FisherSolve::kExact;
  for (const double risk : {0.5, 1.02, 30.0}) {
    SCOPED_TRACE("risk " + std::to_string(risk));
    Fixture f({risk, 0.5 * risk, risk, 2.0 * risk});  // 4 x 16 samples
    for (const bool parallel : {false, true}) {
      SCOPED_TRACE(parallel ? "pcpo" : "cpo");
      agents::GaussianPolicy by_cg = f.policy, by_gram = f.policy;
      std::unique_ptr<Cpo> a = parallel ? std::make_unique<Pcpo>(converged, kLimit) : std::make_unique<Cpo>(converged, kLimit);
      std::unique_ptr<Cpo> b = parallel ? std::make_unique<Pcpo>(exact, kLimit) : std::make_unique<Cpo>(exact, kLimit);
      sim::Rng rng(1, 0);
      const UpdateDiagnostics dc = a->update(f.batches, by_cg, rng);
      const UpdateDiagnostics dx = b->update(f.batches, by_gram, rng);
      EXPECT_EQ(extra(dc, "case"), extra(dx, "case"));
      EXPECT_NEAR(extra(dx, "s"), extra(dc, "s"), 1e-6 * std::abs(extra(dc, "s")));
      EXPECT_NEAR(extra(dx, "q"), extra(dc, "q"), 1e-6 * std::abs(extra(dc, "q")));
      if (parallel)
        for (int i = 0; i < 4; ++i) {
          const std::string s_i = "s_" + std::to_string(i);
          EXPECT_NEAR(extra(dx, s_i), extra(dc, s_i), 1e-6 * std::abs(extra(dc, s_i)));
        }
      EXPECT_EQ(extra(dx, "cg_iterations_g"), 0.0);
      EXPECT_GT(extra(dc, "cg_iterations_g"), 15.0);
      EXPECT_LT(extra(dx, "cg_residual_g"), 1e-9);
      const Eigen::VectorXd sc = by_cg.params() - f.policy.params(), sx = by_gram.params() - f.policy.params();
      ASSERT_GT(sc.norm(), 0.0);
      EXPECT_LT((sx - sc).norm(), 1e-5 * sc.norm());
    }
  }
}

// Which solver cpo.fisher_solve picks: "auto" by the Gram matrix's rows, "exact" up to one chunk, never
// without damping.
TEST(Cpo, FisherSolveChoosesTheExactSolveBySize) {
  CpoConfig c;
  EXPECT_FALSE(solves_fisher_exactly(c, 1, 64));  // "cg", the default
  c.fisher_solve = FisherSolve::kAuto;
  EXPECT_TRUE(solves_fisher_exactly(c, 1, 64));    // lane keeping's pool: 128 rows
  EXPECT_TRUE(solves_fisher_exactly(c, 1, 128));   // 256 rows
  EXPECT_FALSE(solves_fisher_exactly(c, 1, 129));
  EXPECT_TRUE(solves_fisher_exactly(c, 3, 42));    // the intersection: 252 rows
  EXPECT_FALSE(solves_fisher_exactly(c, 3, 64));
  c.fisher_solve = FisherSolve::kExact;
  EXPECT_TRUE(solves_fisher_exactly(c, 3, 256));
  EXPECT_FALSE(solves_fisher_exactly(c, 3, 257));  // beyond one chunk: conjugate gradient
  c.damping = 0.0;
  EXPECT_FALSE(solves_fisher_exactly(c, 1, 16));   // Woodbury needs damping > 0
}

// A non-finite advantage aborts the step with a reason and keeps the old policy.
TEST(Cpo, NonFiniteInputKeepsThePolicy) {
  Fixture f({0.2, 0.5, 0.9, 0.1});
  f.batches[1].risk_advantages[0](3) = std::numeric_limits<double>::quiet_NaN();
  agents::GaussianPolicy policy = f.policy;
  Cpo cpo(CpoConfig{}, kLimit);
  sim::Rng rng(1, 0);
  const UpdateDiagnostics d = cpo.update(f.batches, policy, rng);
  EXPECT_FALSE(d.policy_changed);
  EXPECT_FALSE(d.note.empty());
  EXPECT_EQ(policy.params(), f.policy.params());
}

TEST(Cpo, RejectsSettingsOutOfRange) {
  CpoConfig c;
  c.max_kl = 0.0;
  EXPECT_THROW(Cpo(c, 1.0), std::invalid_argument);
  c = CpoConfig{};
  c.line_search_ratio = 1.0;
  EXPECT_THROW(Cpo(c, 1.0), std::invalid_argument);
  EXPECT_THROW(Cpo(CpoConfig{}, std::numeric_limits<double>::infinity()), std::invalid_argument);
}

// CPO and Parallel CPO at the paper's settings on lane keeping (10 epochs, 16 000 steps, seconds):
// after a one-epoch warm-up the mean action's risk estimate on the evaluation episodes stays at or
// below the limit, and the evaluation return improves from a few hundred below zero to better than
// -20 (docs/training.md, "CPO and Parallel CPO", gives the figures of a 12-epoch run).
TEST(Cpo, CpoAndPcpoLearnLaneKeepingWithinTheRiskLimit) {
  for (const std::string algo : {"cpo", "pcpo"}) {
    SCOPED_TRACE(algo);
    test_support::TrainingSetup s = test_support::shipped();
    s.train.epochs = 10;
    s.train.eval_episodes = 4;
    auto trainer = test_support::make_trainer(s, 2, algo);
    std::vector<EpochStats> epochs;
    trainer->run([&](const EpochStats& e, const Trainer&) { epochs.push_back(e); });
    ASSERT_EQ(epochs.size(), 10u);
    for (std::size_t e = 1; e < epochs.size(); ++e) {
      EXPECT_LE(epochs[e].eval_risk_estimate, s.train.risk_limit) << "epoch " << e + 1;
      EXPECT_EQ(epochs[e].eval_violations, 0.0) << "epoch " << e + 1;
    }
    EXPECT_GT(epochs.back().eval_return, -20.0);
    EXPECT_GT(epochs.back().eval_return, epochs.front().eval_return + 20.0);
    // The learners' own risk estimate ends below the limit too.
    EXPECT_LE(epochs.back().risk_estimate, s.train.risk_limit);
  }
}

}  // namespace
}  // namespace kerb::algorithms
