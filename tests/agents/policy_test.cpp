#include "kerb/agents/policy.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <numbers>
#include <stdexcept>

#include "support/alloc_counter.hpp"

namespace kerb::agents {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kStep = 1e-5;

MatrixXd random_matrix(Eigen::Index rows, Eigen::Index cols, sim::Rng& rng, double scale = 1.0) {
  MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = scale * rng.normal();
  }
  return m;
}

// A small policy with asymmetric bounds and unit-gain outputs, so that tanh and softplus are both
// exercised away from their linear regions.
GaussianPolicy small_policy(sim::Rng& rng, std::vector<Eigen::Index> hidden = {6, 5}) {
  PolicyConfig config;
  config.hidden = std::move(hidden);
  config.init_std = 0.3;
  config.output_scale = 1.0;
  GaussianPolicy policy(3, {-1.0, -0.5}, {2.0, 0.5}, config);
  policy.init(rng);
  return policy;
}

// Central differences of a scalar function of the policy's parameters.
VectorXd numeric_gradient(GaussianPolicy& policy, const std::function<double()>& f) {
  VectorXd fd(policy.param_count());
  for (Eigen::Index p = 0; p < policy.param_count(); ++p) {
    const double saved = policy.params()(p);
    policy.params()(p) = saved + kStep;
    const double up = f();
    policy.params()(p) = saved - kStep;
    const double down = f();
    policy.params()(p) = saved;
    fd(p) = (up - down) / (2 * kStep);
  }
  return fd;
}

double relative_error(const Eigen::Ref<const MatrixXd>& a, const Eigen::Ref<const MatrixXd>& b) {
  return (a - b).norm() / b.norm();
}

TEST(GaussianPolicy, ZeroNetworkOutputsGiveTheBoundsCentreAndInitStd) {
  GaussianPolicy policy(2, {-1.0, 0.0}, {3.0, 1.0}, PolicyConfig{});
  policy.params().setZero();
  PolicyWorkspace ws;
  policy.forward(MatrixXd::Constant(2, 3, 0.7), ws);
  for (Eigen::Index i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(ws.mean(0, i), 1.0);
    EXPECT_DOUBLE_EQ(ws.mean(1, i), 0.5);
    EXPECT_NEAR(ws.stddev(0, i), 0.2, 1e-15);
    EXPECT_NEAR(ws.stddev(1, i), 0.2, 1e-15);
  }
}

TEST(GaussianPolicy, InitialStdIsCloseToInitStdWithTheDefaultOutputScale) {
  sim::Rng rng(21);
  PolicyConfig config;
  config.init_std = 0.05;
  GaussianPolicy policy(2, {-0.785}, {0.785}, config);
  policy.init(rng);
  PolicyWorkspace ws;
  policy.forward(random_matrix(2, 200, rng), ws);
  EXPECT_NEAR(ws.stddev.minCoeff(), 0.05, 0.002);
  EXPECT_NEAR(ws.stddev.maxCoeff(), 0.05, 0.002);
  EXPECT_LT(ws.mean.cwiseAbs().maxCoeff(), 0.05);  // close to the centre 0
}

TEST(GaussianPolicy, StdNeverFallsBelowTheFloor) {
  sim::Rng rng(22);
  GaussianPolicy policy = small_policy(rng);
  // Drive z_sigma to -1000 through the output biases (the last entries: b of the last layer).
  const Eigen::Index n = policy.param_count();
  policy.params()(n - 1) = -1000.0;
  policy.params()(n - 2) = -1000.0;
  PolicyWorkspace ws;
  policy.forward(random_matrix(3, 50, rng), ws);
  EXPECT_GE(ws.stddev.minCoeff(), policy.config().std_floor);
  EXPECT_NEAR(ws.stddev.maxCoeff(), policy.config().std_floor, 1e-15);
}

TEST(GaussianPolicy, TanhMeanStaysWithinTheActionBounds) {
  sim::Rng rng(23);
  GaussianPolicy policy = small_policy(rng);
  policy.params() *= 50.0;  // saturate tanh
  PolicyWorkspace ws;
  policy.forward(random_matrix(3, 500, rng, 10.0), ws);
  EXPECT_GE(ws.mean.row(0).minCoeff(), -1.0);
  EXPECT_LE(ws.mean.row(0).maxCoeff(), 2.0);
  EXPECT_GE(ws.mean.row(1).minCoeff(), -0.5);
  EXPECT_LE(ws.mean.row(1).maxCoeff(), 0.5);
  EXPECT_GT(ws.mean.row(0).maxCoeff(), 1.9);  // and it does reach towards them
}

TEST(GaussianPolicy, LogProbAndEntropyMatchTheDiagonalGaussianFormulas) {
  sim::Rng rng(24);
  const GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 4, rng);
  const MatrixXd actions = random_matrix(2, 4, rng);
  PolicyWorkspace ws;
  const VectorXd log_prob = policy.log_prob(states, actions, ws);
  const VectorXd entropy = policy.entropy(states, ws);
  const double log_two_pi = std::log(2.0 * std::numbers::pi);
  for (Eigen::Index i = 0; i < 4; ++i) {
    double lp = 0.0, h = 0.0;
    for (Eigen::Index k = 0; k < 2; ++k) {
      const double m = ws.mean(k, i), s = ws.stddev(k, i), a = actions(k, i);
      lp += std::log(std::exp(-0.5 * (a - m) * (a - m) / (s * s)) / (s * std::sqrt(2.0 * std::numbers::pi)));
      h += 0.5 * (1.0 + log_two_pi) + std::log(s);
    }
    EXPECT_NEAR(log_prob(i), lp, 1e-12);
    EXPECT_NEAR(entropy(i), h, 1e-12);
  }
}

TEST(GaussianPolicy, KlOfAPolicyWithItselfIsZeroAndSoIsItsGradient) {
  sim::Rng rng(25);
  const GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 6, rng);
  PolicyWorkspace ws;
  policy.forward(states, ws);
  const MatrixXd mean = ws.mean, stddev = ws.stddev;
  EXPECT_EQ(policy.mean_kl(states, mean, stddev, ws), 0.0);
  VectorXd grad = VectorXd::Zero(policy.param_count());
  policy.kl_gradient(states, mean, stddev, ws, grad);
  EXPECT_LT(grad.cwiseAbs().maxCoeff(), 1e-15);
}

TEST(GaussianPolicy, KlMatchesHandComputedOneDimensionalCases) {
  // KL(N(m0, s0^2) || N(m1, s1^2)) = log(s1/s0) + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2.
  // N(0, 1) || N(1, 2^2): log 2 + (1 + 1) / 8 - 0.5 = 0.693147181 - 0.25 = 0.443147181.
  // N(0.5, 0.3^2) || N(-0.2, 0.6^2): log 2 + (0.09 + 0.49) / 0.72 - 0.5 = 0.693147181 + 0.305555556.
  // N(1, 2^2) || N(0, 1): log 0.5 + (4 + 1) / 2 - 0.5 = 2 - 0.693147181 (KL is not symmetric).
  MatrixXd m0(1, 3), s0(1, 3), m1(1, 3), s1(1, 3);
  m0 << 0.0, 0.5, 1.0;
  s0 << 1.0, 0.3, 2.0;
  m1 << 1.0, -0.2, 0.0;
  s1 << 2.0, 0.6, 1.0;
  VectorXd per_sample;
  const double mean = GaussianPolicy::kl(m0, s0, m1, s1, per_sample);
  ASSERT_EQ(per_sample.size(), 3);
  EXPECT_NEAR(per_sample(0), 0.443147181, 1e-9);
  EXPECT_NEAR(per_sample(1), 0.998702737, 1e-9);
  EXPECT_NEAR(per_sample(2), 1.306852819, 1e-9);
  EXPECT_NEAR(mean, (0.443147181 + 0.998702737 + 1.306852819) / 3.0, 1e-9);
}

TEST(GaussianPolicy, LogProbGradientMatchesCentralDifferences) {
  sim::Rng rng(26);
  GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 5, rng);
  const MatrixXd actions = random_matrix(2, 5, rng, 0.5);
  const VectorXd weights = random_matrix(5, 1, rng);
  PolicyWorkspace ws;
  VectorXd grad = VectorXd::Zero(policy.param_count());
  const double objective = policy.log_prob_gradient(states, actions, weights, ws, grad);
  auto f = [&] { return policy.log_prob(states, actions, ws).dot(weights); };
  EXPECT_NEAR(objective, f(), 1e-14);
  EXPECT_LT(relative_error(grad, numeric_gradient(policy, f)), 1e-7);
}

// A small policy whose log-probabilities are of the clipped actions, clip bounds inside the mean's
// range so that means on both sides of a bound occur.
GaussianPolicy clipped_policy(sim::Rng& rng) {
  PolicyConfig config;
  config.hidden = {6, 5};
  config.init_std = 0.3;
  config.output_scale = 1.0;
  config.clip_low = {-0.6, -0.3};
  config.clip_high = {1.2, 0.25};
  GaussianPolicy policy(3, {-1.0, -0.5}, {2.0, 0.5}, config);
  policy.init(rng);
  return policy;
}

// The mass of N(m, s^2) beyond a bound by Simpson's rule on 12 s past the bound or the mean, whichever
// is farther (the rest is below 1e-32 of it): an independent check of log Phi.
double gaussian_mass_beyond(double bound, double m, double s, bool below) {
  const int n = 200000;
  const double from = bound, to = below ? std::min(bound, m) - 12.0 * s : std::max(bound, m) + 12.0 * s;
  const double h = (to - from) / n;
  double sum = 0.0;
  for (int j = 0; j <= n; ++j) {
    const double x = from + j * h, u = (x - m) / s;
    const double pdf = std::exp(-0.5 * u * u) / (s * std::sqrt(2.0 * std::numbers::pi));
    sum += (j == 0 || j == n ? 1.0 : (j % 2 == 1 ? 4.0 : 2.0)) * pdf;
  }
  return std::abs(sum * h / 3.0);
}

TEST(GaussianPolicy, ClippedLogProbIsTheMassBeyondABoundAndTheDensityInside) {
  sim::Rng rng(31);
  const GaussianPolicy policy = clipped_policy(rng);
  const MatrixXd states = random_matrix(3, 3, rng);
  MatrixXd actions(2, 3);
  actions << -0.6, 5.0, 0.3,   // entry 0: at the low bound, far beyond the high one, inside
      -2.0, 0.1, 0.25;         // entry 1: beyond the low bound, inside, at the high bound
  PolicyWorkspace ws;
  const VectorXd log_prob = policy.log_prob(states, actions, ws);
  const double low[2] = {-0.6, -0.3}, high[2] = {1.2, 0.25};
  for (Eigen::Index i = 0; i < 3; ++i) {
    double lp = 0.0;
    for (Eigen::Index k = 0; k < 2; ++k) {
      const double m = ws.mean(k, i), s = ws.stddev(k, i), a = actions(k, i);
      if (a <= low[k]) {
        lp += std::log(gaussian_mass_beyond(low[k], m, s, true));
      } else if (a >= high[k]) {
        lp += std::log(gaussian_mass_beyond(high[k], m, s, false));
      } else {
        lp += -0.5 * (a - m) * (a - m) / (s * s) - std::log(s * std::sqrt(2.0 * std::numbers::pi));
      }
    }
    EXPECT_NEAR(log_prob(i), lp, 1e-8) << "sample " << i;
  }
}

TEST(GaussianPolicy, ClippedLogProbGradientMatchesCentralDifferences) {
  sim::Rng rng(32);
  GaussianPolicy policy = clipped_policy(rng);
  const MatrixXd states = random_matrix(3, 8, rng);
  const MatrixXd actions = random_matrix(2, 8, rng, 0.6);  // some of them beyond a bound, some inside
  const VectorXd weights = random_matrix(8, 1, rng);
  int beyond = 0;
  for (Eigen::Index i = 0; i < 8; ++i)
    beyond += (actions(0, i) <= -0.6 || actions(0, i) >= 1.2) + (actions(1, i) <= -0.3 || actions(1, i) >= 0.25);
  ASSERT_GE(beyond, 3);
  ASSERT_LE(beyond, 13);
  PolicyWorkspace ws;
  VectorXd grad = VectorXd::Zero(policy.param_count());
  const double objective = policy.log_prob_gradient(states, actions, weights, ws, grad);
  auto f = [&] { return policy.log_prob(states, actions, ws).dot(weights); };
  EXPECT_NEAR(objective, f(), 1e-14);
  EXPECT_LT(relative_error(grad, numeric_gradient(policy, f)), 1e-7);
}

// A mean 40 standard deviations inside a bound: Phi underflows in erfc's form, the asymptotic series
// takes over, and the log-probability and its gradient stay finite.
TEST(GaussianPolicy, ClippedLogProbStaysFiniteFarInTheTail) {
  PolicyConfig config;
  config.hidden = {2};
  config.init_std = 0.01;
  config.std_floor = 1e-4;
  config.output_scale = 0.0;  // zero outputs: mean = 0, std = init_std in every state
  config.clip_low = {-0.2};
  config.clip_high = {0.4};
  GaussianPolicy policy(1, {-1.0}, {1.0}, config);
  sim::Rng rng(33);
  policy.init(rng);
  MatrixXd states = MatrixXd::Zero(1, 4);
  MatrixXd actions(1, 4);
  actions << -0.2, -0.3, 0.4, 0.2999;  // x = -20 and -20 (low); -40 (high); inside
  PolicyWorkspace ws;
  const VectorXd lp = policy.log_prob(states, actions, ws);
  // log Phi(-20) = -203.9171553711 and log Phi(-40) = -804.6084420138 (mpmath, 30 digits)
  EXPECT_NEAR(lp(0), -203.91715537110, 1e-8);
  EXPECT_EQ(lp(1), lp(0));  // every sample beyond a bound has the same probability
  EXPECT_NEAR(lp(2), -804.60844201375, 1e-7);
  VectorXd grad = VectorXd::Zero(policy.param_count());
  policy.log_prob_gradient(states, actions, VectorXd::Ones(4), ws, grad);
  EXPECT_TRUE(grad.allFinite());
}

TEST(GaussianPolicy, ClipBoundsMustBeOnePerEntryWithLowBelowHigh) {
  PolicyConfig config;
  config.clip_low = {0.0};
  config.clip_high = {0.0};
  EXPECT_THROW(GaussianPolicy(2, {-1.0}, {1.0}, config), std::invalid_argument);
  config.clip_high = {0.5, 1.0};
  EXPECT_THROW(GaussianPolicy(2, {-1.0}, {1.0}, config), std::invalid_argument);
  config.clip_high = {0.5};
  EXPECT_NO_THROW(GaussianPolicy(2, {-1.0}, {1.0}, config));
}

TEST(GaussianPolicy, KlGradientMatchesCentralDifferences) {
  sim::Rng rng(27);
  GaussianPolicy old_policy = small_policy(rng);
  GaussianPolicy policy = old_policy;
  policy.params() += 0.3 * random_matrix(policy.param_count(), 1, rng);
  const MatrixXd states = random_matrix(3, 5, rng);
  PolicyWorkspace ws;
  old_policy.forward(states, ws);
  const MatrixXd old_mean = ws.mean, old_std = ws.stddev;
  VectorXd grad = VectorXd::Zero(policy.param_count());
  const double kl = policy.kl_gradient(states, old_mean, old_std, ws, grad);
  EXPECT_GT(kl, 1e-3);
  auto f = [&] { return policy.mean_kl(states, old_mean, old_std, ws); };
  EXPECT_LT(relative_error(grad, numeric_gradient(policy, f)), 1e-7);
}

TEST(GaussianPolicy, EntropyGradientMatchesCentralDifferences) {
  sim::Rng rng(28);
  GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 5, rng);
  PolicyWorkspace ws;
  VectorXd grad = VectorXd::Zero(policy.param_count());
  policy.entropy_gradient(states, ws, grad);
  auto f = [&] { return policy.entropy(states, ws).mean(); };
  EXPECT_LT(relative_error(grad, numeric_gradient(policy, f)), 1e-7);
}

TEST(GaussianPolicy, MeanRegressionGradientMatchesCentralDifferencesAndLeavesTheStdAlone) {
  sim::Rng rng(29);
  GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 5, rng);
  const MatrixXd targets = random_matrix(2, 5, rng, 0.5);
  PolicyWorkspace ws;
  VectorXd grad = VectorXd::Zero(policy.param_count());
  const double loss = policy.mean_regression_gradient(states, targets, ws, grad);
  // The loss by hand: squared errors in units of each entry's half range (1.5 and 0.5 here).
  auto f = [&] {
    policy.forward(states, ws);
    const Eigen::Array2d half_range(1.5, 0.5);
    return 0.5 * ((ws.mean - targets).array().colwise() / half_range).square().sum() / 5.0;
  };
  EXPECT_NEAR(loss, f(), 1e-14);
  EXPECT_GT(loss, 1e-3);
  EXPECT_LT(relative_error(grad, numeric_gradient(policy, f)), 1e-7);
  // Parameters that move only the std (the output layer's sigma rows) get no gradient at all.
  const VectorXd moves_mean = numeric_gradient(policy, [&] {
    policy.forward(states, ws);
    return ws.mean.sum();
  });
  int std_only = 0;
  for (Eigen::Index p = 0; p < policy.param_count(); ++p) {
    if (moves_mean(p) != 0.0) continue;
    ++std_only;
    EXPECT_EQ(grad(p), 0.0) << "parameter " << p;
  }
  EXPECT_GT(std_only, 0);
}

// The explicit Fisher matrix F = mean_s J_s^T M_s J_s, J_s from central differences of (mean, std).
MatrixXd explicit_fisher(GaussianPolicy& policy, const MatrixXd& states) {
  const Eigen::Index n = policy.param_count(), a = policy.action_dim(), batch = states.cols();
  PolicyWorkspace ws;
  MatrixXd fisher = MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < batch; ++i) {
    MatrixXd jacobian(2 * a, n);  // rows: mean entries, then std entries
    for (Eigen::Index p = 0; p < n; ++p) {
      const double saved = policy.params()(p);
      policy.params()(p) = saved + kStep;
      policy.forward(states.col(i), ws);
      VectorXd up(2 * a);
      up << ws.mean.col(0), ws.stddev.col(0);
      policy.params()(p) = saved - kStep;
      policy.forward(states.col(i), ws);
      VectorXd down(2 * a);
      down << ws.mean.col(0), ws.stddev.col(0);
      policy.params()(p) = saved;
      jacobian.col(p) = (up - down) / (2 * kStep);
    }
    policy.forward(states.col(i), ws);
    VectorXd m(2 * a);
    m << ws.stddev.col(0).array().square().inverse().matrix(),
        2.0 * ws.stddev.col(0).array().square().inverse().matrix();
    fisher += jacobian.transpose() * m.asDiagonal() * jacobian;
  }
  return fisher / static_cast<double>(batch);
}

TEST(GaussianPolicy, FisherVectorProductMatchesTheExplicitFisherMatrix) {
  sim::Rng rng(29);
  GaussianPolicy policy = small_policy(rng, {3});  // 3 -> 3 -> 4: 28 parameters
  const MatrixXd states = random_matrix(3, 4, rng);
  const MatrixXd fisher = explicit_fisher(policy, states);
  const Eigen::Index n = policy.param_count();

  // Column by column, (F + damping I) e_j.
  PolicyWorkspace ws;
  MatrixXd from_products(n, n);
  VectorXd out(n);
  for (Eigen::Index j = 0; j < n; ++j) {
    policy.fisher_vector_product(states, VectorXd::Unit(n, j), 0.0, ws, out);
    from_products.col(j) = out;
  }
  EXPECT_LT(relative_error(from_products, fisher), 1e-7);
  // Symmetric (to rounding) and positive semi-definite.
  EXPECT_LT((from_products - from_products.transpose()).cwiseAbs().maxCoeff(),
            1e-12 * fisher.cwiseAbs().maxCoeff());
  const Eigen::SelfAdjointEigenSolver<MatrixXd> eigen(0.5 * (from_products + from_products.transpose()));
  EXPECT_GT(eigen.eigenvalues().minCoeff(), -1e-12 * eigen.eigenvalues().maxCoeff());

  // A random direction, with damping.
  const VectorXd v = random_matrix(n, 1, rng);
  policy.fisher_vector_product(states, v, 0.1, ws, out);
  EXPECT_LT(relative_error(out, fisher * v + 0.1 * v), 1e-7);
}

// The products of a solve (after one forward pass) go through the network's Jacobian factors: the same F v
// as forward mode to rounding, on the small policy's explicit matrix and on the paper's 2 x 100 net with
// three actions over 300 samples; with ws.factored_fisher off, forward mode itself.
// The exact solve through the samples' Gram matrix against the dense (F + damping I) built from
// products and solved by Cholesky, and against conjugate gradient run to convergence: fewer samples
// than parameters (F of low rank, the case it is for), two actions, several right-hand sides.
TEST(GaussianPolicy, ExactFisherSolveAgreesWithTheDenseSolveAndConjugateGradient) {
  sim::Rng rng(41);
  const GaussianPolicy policy = small_policy(rng);  // 3 -> 6 -> 5 -> 4 outputs, 83 parameters
  const Eigen::Index n = policy.param_count();
  for (const Eigen::Index batch : {Eigen::Index{3}, Eigen::Index{9}}) {
    SCOPED_TRACE(batch);
    const MatrixXd states = random_matrix(3, batch, rng);
    PolicyWorkspace ws;
    policy.forward(states, ws);
    const double damping = 0.01;
    MatrixXd dense(n, n);
    VectorXd column(n);
    for (Eigen::Index j = 0; j < n; ++j) {
      policy.fisher_vector_product_after_forward(VectorXd::Unit(n, j), damping, ws, column);
      dense.col(j) = column;
    }
    dense = 0.5 * (dense + dense.transpose());
    const MatrixXd rhs = random_matrix(n, 3, rng);
    const MatrixXd expected = dense.llt().solve(rhs);
    MatrixXd x(n, 3);
    ASSERT_TRUE(policy.fisher_solve_after_forward(rhs, damping, ws, x));
    EXPECT_LT(relative_error(x, expected), 1e-9);
    // The residual of the exact solve, through the products conjugate gradient uses.
    policy.fisher_vector_product_after_forward(x.col(0), damping, ws, column);
    EXPECT_LT((column - rhs.col(0)).norm(), 1e-9 * rhs.col(0).norm());
    // Conjugate gradient, many iterations from x = 0 (in exact arithmetic at most n): the same x.
    VectorXd r = rhs.col(1), d = r, cg = VectorXd::Zero(n), ad(n);
    for (int k = 0; k < 4 * n && r.norm() > 1e-14 * rhs.col(1).norm(); ++k) {
      policy.fisher_vector_product_after_forward(d, damping, ws, ad);
      const double alpha = r.squaredNorm() / d.dot(ad);
      cg += alpha * d;
      const VectorXd next = r - alpha * ad;
      d = next + (next.squaredNorm() / r.squaredNorm()) * d;
      r = next;
    }
    EXPECT_LT(relative_error(x.col(1), cg), 1e-7);
  }
  MatrixXd x(n, 1);
  PolicyWorkspace ws;
  policy.forward(random_matrix(3, 2, rng), ws);
  EXPECT_THROW(policy.fisher_solve_after_forward(MatrixXd::Ones(n, 1), 0.0, ws, x), std::invalid_argument);
  EXPECT_THROW(policy.fisher_solve_after_forward(MatrixXd::Ones(n - 1, 1), 0.1, ws, x), std::invalid_argument);
}

TEST(GaussianPolicy, FisherProductsAfterAForwardPassAgreeWithForwardMode) {
  sim::Rng rng(34);
  GaussianPolicy small = small_policy(rng, {3});
  const MatrixXd small_states = random_matrix(3, 4, rng);
  const MatrixXd fisher = explicit_fisher(small, small_states);
  PolicyWorkspace ws;
  small.forward(small_states, ws);
  const VectorXd u = random_matrix(small.param_count(), 1, rng);
  VectorXd out(small.param_count());
  small.fisher_vector_product_after_forward(u, 0.1, ws, out);
  EXPECT_LT(relative_error(out, fisher * u + 0.1 * u), 1e-7);

  PolicyConfig config;
  config.output_scale = 1.0;
  GaussianPolicy policy(6, {-3.0, -3.0, -3.0}, {3.0, 3.0, 3.0}, config);
  policy.init(rng);
  const MatrixXd states = random_matrix(6, 300, rng);
  PolicyWorkspace factored, forward_mode;
  forward_mode.factored_fisher = false;
  policy.forward(states, factored);
  policy.forward(states, forward_mode);
  VectorXd a(policy.param_count()), b(policy.param_count()), c(policy.param_count());
  for (int k = 0; k < 3; ++k) {
    const VectorXd v = random_matrix(policy.param_count(), 1, rng);
    policy.fisher_vector_product_after_forward(v, 0.01, factored, a);
    policy.fisher_vector_product_after_forward(v, 0.01, forward_mode, b);
    policy.fisher_vector_product(states, v, 0.01, forward_mode, c);  // one product: forward mode
    EXPECT_LT(relative_error(a, b), 1e-12) << "direction " << k;
    EXPECT_EQ(b, c) << "direction " << k;
    EXPECT_NE(a, b) << "direction " << k;  // the factored product sums in another order
  }
}

TEST(GaussianPolicy, FisherIsTheHessianOfTheMeanKlAtTheOldPolicy) {
  sim::Rng rng(30);
  GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 6, rng);
  PolicyWorkspace ws;
  policy.forward(states, ws);
  const MatrixXd old_mean = ws.mean, old_std = ws.stddev;
  const VectorXd v = random_matrix(policy.param_count(), 1, rng);
  VectorXd fv(policy.param_count());
  policy.fisher_vector_product(states, v, 0.0, ws, fv);

  // H v = d/dh grad KL(old || theta + h v) at h = 0, by central differences of the exact gradient.
  const VectorXd theta = policy.params();
  VectorXd up = VectorXd::Zero(policy.param_count()), down = VectorXd::Zero(policy.param_count());
  policy.params() = theta + kStep * v;
  policy.kl_gradient(states, old_mean, old_std, ws, up);
  policy.params() = theta - kStep * v;
  policy.kl_gradient(states, old_mean, old_std, ws, down);
  policy.params() = theta;
  EXPECT_LT(relative_error(fv, (up - down) / (2 * kStep)), 1e-6);
}

TEST(GaussianPolicy, FisherVectorProductMayWriteOverItsDirection) {
  sim::Rng rng(31);
  const GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 4, rng);
  VectorXd v = random_matrix(policy.param_count(), 1, rng);
  PolicyWorkspace ws;
  VectorXd expected(policy.param_count());
  policy.fisher_vector_product(states, v, 0.1, ws, expected);
  policy.fisher_vector_product(states, v, 0.1, ws, v);
  EXPECT_EQ(v, expected);
}

TEST(GaussianPolicy, SampleIsMeanPlusStdTimesTheRngsNormals) {
  sim::Rng rng(32);
  const GaussianPolicy policy = small_policy(rng);
  const MatrixXd states = random_matrix(3, 5, rng);
  PolicyWorkspace ws;
  sim::Rng draw(99), replay(99);
  const MatrixXd actions = policy.sample(states, draw, ws);
  for (Eigen::Index i = 0; i < 5; ++i) {
    for (Eigen::Index k = 0; k < 2; ++k) {
      EXPECT_EQ(actions(k, i), ws.mean(k, i) + ws.stddev(k, i) * replay.normal());
    }
  }
  sim::Rng single(99);
  EXPECT_EQ(policy.sample(VectorXd(states.col(0)), single), actions.col(0));
  EXPECT_EQ(policy.mean_action(VectorXd(states.col(0))), ws.mean.col(0));
}

TEST(GaussianPolicy, RejectsSettingsOutOfRange) {
  PolicyConfig config;
  EXPECT_THROW(GaussianPolicy(2, {1.0}, {1.0}, config), std::invalid_argument);  // low == high
  EXPECT_THROW(GaussianPolicy(2, {0.0}, {1.0, 2.0}, config), std::invalid_argument);
  EXPECT_THROW(GaussianPolicy(0, {0.0}, {1.0}, config), std::invalid_argument);
  config.init_std = 1e-3;  // == floor
  EXPECT_THROW(GaussianPolicy(2, {0.0}, {1.0}, config), std::invalid_argument);
  config.init_std = 0.2;
  config.std_floor = 0.0;
  EXPECT_THROW(GaussianPolicy(2, {0.0}, {1.0}, config), std::invalid_argument);
}

TEST(GaussianPolicy, BatchOperationsDoNotAllocateOnceTheWorkspaceIsSized) {
  if (!kerb::test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off (sanitizer build)";
  sim::Rng rng(33);
  GaussianPolicy policy(2, {-0.785}, {0.785}, PolicyConfig{});  // the paper's 2 x 100 ELU policy
  policy.init(rng);
  const MatrixXd states = random_matrix(2, 64, rng);
  const MatrixXd actions = random_matrix(1, 64, rng, 0.2);
  const VectorXd weights = random_matrix(64, 1, rng);
  const VectorXd v = random_matrix(policy.param_count(), 1, rng);
  PolicyWorkspace ws;
  policy.forward(states, ws);
  const MatrixXd old_mean = ws.mean, old_std = ws.stddev;
  VectorXd grad = VectorXd::Zero(policy.param_count()), fv(policy.param_count());
  policy.fisher_vector_product(states, v, 0.1, ws, fv);  // sizes the Fisher scratch
  policy.fisher_vector_product_after_forward(v, 0.1, ws, fv);  // and the Jacobian factors
  kerb::test::AllocationGuard guard;
  policy.sample(states, rng, ws);
  policy.log_prob(states, actions, ws);
  policy.entropy(states, ws);
  policy.mean_kl(states, old_mean, old_std, ws);
  policy.log_prob_gradient(states, actions, weights, ws, grad);
  policy.kl_gradient(states, old_mean, old_std, ws, grad);
  policy.entropy_gradient(states, ws, grad);
  policy.fisher_vector_product(states, v, 0.1, ws, fv);
  policy.fisher_vector_product_after_forward(v, 0.1, ws, fv);
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace kerb::agents
