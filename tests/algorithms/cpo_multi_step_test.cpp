// CPO's step with m constraints against an exact brute force in 2-D (every vertex, chord end and the
// trust region's own optimum), its KKT conditions in up to 6-D, the degenerate constraints (b_i = 0,
// parallel b's), and m = 1 against the single-constraint solver, to the bit.
#include "kerb/algorithms/cpo_multi_step.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace kerb::algorithms {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

double uniform(std::mt19937_64& rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }

VectorXd normal_vector(std::mt19937_64& rng, Eigen::Index n) {
  std::normal_distribution<double> d;
  VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) v(i) = d(rng);
  return v;
}

// H = Q diag(d) Q^T, d log-spaced over [1, cond], Q a random orthogonal matrix.
MatrixXd random_spd(std::mt19937_64& rng, Eigen::Index n, double cond) {
  const MatrixXd A = MatrixXd::NullaryExpr(n, n, [&]() { return std::normal_distribution<double>()(rng); });
  const Eigen::HouseholderQR<MatrixXd> qr(A);
  const MatrixXd Q = qr.householderQ();
  VectorXd d(n);
  for (Eigen::Index i = 0; i < n; ++i) d(i) = std::pow(cond, n > 1 ? static_cast<double>(i) / static_cast<double>(n - 1) : 0.0);
  return Q * d.asDiagonal() * Q.transpose();
}

// The exact optimum in 2-D, in y = L^T x (H = L L^T): maximize gt.y subject to c_i + bt_i.y <= 0 and
// |y| <= R. A linear objective's maximum over a disk cut by half-planes lies at the disk's own optimum,
// at an end of a chord, or at a vertex of two lines inside the disk: all are tried. The point of the
// half-planes nearest the origin (the recovery's direction) lies at the origin, at a line's foot point
// or at a vertex.
struct Brute {
  bool feasible = false;
  double objective = -1e300;
  Eigen::Vector2d y_best = Eigen::Vector2d::Zero();
  double nearest = 1e300;  // |y*| of the half-planes' point nearest the origin
  Eigen::Vector2d y_nearest = Eigen::Vector2d::Zero();
};

Brute brute_force(const Eigen::Vector2d& gt, const std::vector<Eigen::Vector2d>& bt, const VectorXd& c, double R) {
  const auto m = static_cast<Eigen::Index>(bt.size());
  double scale = R * gt.norm();
  for (Eigen::Index i = 0; i < m; ++i) scale = std::max(scale, std::abs(c(i)) + R * bt[static_cast<std::size_t>(i)].norm());
  const double tol = 1e-11 * scale;
  auto lines_ok = [&](const Eigen::Vector2d& y) {
    for (Eigen::Index i = 0; i < m; ++i)
      if (c(i) + bt[static_cast<std::size_t>(i)].dot(y) > tol) return false;
    return true;
  };
  std::vector<Eigen::Vector2d> candidates, nearest_candidates{Eigen::Vector2d::Zero()};
  if (gt.norm() > 0.0) candidates.push_back(R * gt / gt.norm());
  for (Eigen::Index i = 0; i < m; ++i) {
    const Eigen::Vector2d& b = bt[static_cast<std::size_t>(i)];
    const double bb = b.squaredNorm();
    if (bb == 0.0) continue;
    const Eigen::Vector2d foot = (-c(i) / bb) * b, along(-b(1) / std::sqrt(bb), b(0) / std::sqrt(bb));
    nearest_candidates.push_back(foot);
    const double half_sq = R * R - foot.squaredNorm();
    if (half_sq >= 0.0)
      for (const double side : {-1.0, 1.0}) candidates.push_back(foot + side * std::sqrt(half_sq) * along);
    for (Eigen::Index j = i + 1; j < m; ++j) {
      Eigen::Matrix2d M;
      M.row(0) = b.transpose();
      M.row(1) = bt[static_cast<std::size_t>(j)].transpose();
      if (std::abs(M.determinant()) < 1e-14 * M.norm() * M.norm()) continue;
      const Eigen::Vector2d v = M.inverse() * Eigen::Vector2d(-c(i), -c(j));
      nearest_candidates.push_back(v);
      if (v.norm() <= R * (1.0 + 1e-12)) candidates.push_back(v);
    }
  }
  Brute out;
  for (const Eigen::Vector2d& y : candidates) {
    if (y.norm() > R * (1.0 + 1e-9) || !lines_ok(y)) continue;
    out.feasible = true;
    if (gt.dot(y) > out.objective) out.objective = gt.dot(y), out.y_best = y;
  }
  for (const Eigen::Vector2d& y : nearest_candidates)
    if (lines_ok(y) && y.norm() < out.nearest) out.nearest = y.norm(), out.y_nearest = y;
  return out;
}

// m = 1 is the single-constraint solver's answer, every field to the bit.
TEST(CpoMultiStep, OneConstraintIsTheSingleConstraintSolver) {
  std::mt19937_64 rng(5);
  for (int k = 0; k < 2000; ++k) {
    LinearizedProblem one;
    one.q = std::pow(10.0, uniform(rng, -3.0, 2.0));
    one.s = k % 17 == 0 ? 0.0 : std::pow(10.0, uniform(rng, -6.0, 2.0));
    one.r = uniform(rng, -1.0, 1.0) * std::sqrt(one.q * one.s);
    one.c = uniform(rng, -2.0, 2.0) * std::sqrt(2.0 * 0.01 * one.s) + (k % 13 == 0 ? 0.5 : 0.0);
    one.delta = 0.01;
    const LinearizedStep a = solve_linearized_step(one);
    MultiLinearizedProblem multi;
    multi.q = one.q;
    multi.r = VectorXd::Constant(1, one.r);
    multi.S = MatrixXd::Constant(1, 1, one.s);
    multi.c = VectorXd::Constant(1, one.c);
    multi.delta = one.delta;
    const MultiLinearizedStep b = solve_linearized_step(multi);
    ASSERT_EQ(b.cpo_case, a.cpo_case) << k;
    EXPECT_EQ(b.coef_g, a.coef_g) << k;
    EXPECT_EQ(b.coef_b(0), a.coef_b) << k;
    EXPECT_EQ(b.lambda, a.lambda) << k;
    EXPECT_EQ(b.nu(0), a.nu) << k;
    EXPECT_EQ(b.predicted_gain, a.predicted_gain) << k;
    EXPECT_EQ(b.predicted_risk_change(0), a.predicted_risk_change) << k;
    EXPECT_EQ(linearized_feasible(multi.c, multi.S, multi.delta), linearized_feasible(one.c, one.s, one.delta)) << k;
  }
}

// Thousands of random 2-D problems with 2 and 3 constraints (every combination of active, inactive and
// violated ones, conditioning up to 1e4) against the brute force: the same feasibility, the same
// optimum, a feasible step inside the trust region; where infeasible, the recovery points the
// shortest way to the constraints' set.
TEST(CpoMultiStep, RandomProblemsMatchTheBruteForce) {
  std::mt19937_64 rng(42);
  int feasible = 0, infeasible = 0, active_two = 0, empty = 0, far = 0;
  std::vector<int> cases(7, 0);
  for (int k = 0; k < 6000; ++k) {
    const Eigen::Index m = 2 + k % 2;
    const MatrixXd H = random_spd(rng, 2, std::pow(10.0, uniform(rng, 0.0, 4.0)));
    const double delta = std::pow(10.0, uniform(rng, -3.0, -1.0)), R = std::sqrt(2.0 * delta);
    const VectorXd g = normal_vector(rng, 2) * std::pow(10.0, uniform(rng, -1.0, 1.0));
    MatrixXd B(2, m);
    VectorXd c(m);
    const Eigen::LLT<MatrixXd> llt(H);
    for (Eigen::Index i = 0; i < m; ++i) {
      B.col(i) = normal_vector(rng, 2) * std::pow(10.0, uniform(rng, -1.0, 1.0));
      const double S_i = std::sqrt(2.0 * delta * B.col(i).dot(llt.solve(B.col(i))));
      c(i) = uniform(rng, -1.5, 1.2) * S_i;  // from inactive to out of reach
    }
    MultiLinearizedStep info;
    const VectorXd x = solve_linearized_step(H, g, B, c, delta, &info);
    const std::string label = "problem " + std::to_string(k) + " case " + cpo_case_name(info.cpo_case);
    ++cases[static_cast<std::size_t>(info.cpo_case)];
    ASSERT_NE(info.cpo_case, CpoCase::kInvalid) << label << " " << info.reason;
    // y = L^T x with H = L L^T; g^T x = (L^-1 g)^T y.
    const MatrixXd L = llt.matrixL();
    const Eigen::Vector2d gt = L.triangularView<Eigen::Lower>().solve(g);
    std::vector<Eigen::Vector2d> bt;
    for (Eigen::Index i = 0; i < m; ++i) bt.push_back(L.triangularView<Eigen::Lower>().solve(B.col(i)));
    const Brute ref = brute_force(gt, bt, c, R);
    // Cases 1 and 2 scale the step by 1 / lambda, lambda = sqrt(A / B) with A = q - r_A^T S_AA^-1 r_A: from
    // the rounded q, r, S the solver knows A to about eps q, a relative error eps q / A in the step's
    // scale (as for one constraint, cpo_step_test.cpp). The check's slack adds 16 eps q / A, A computed
    // accurately from the vectors: the part of g H^-1-orthogonal to the active b's.
    double cancellation = 0.0;
    if (info.lambda > 0.0 && info.nu.maxCoeff() > 0.0) {
      std::vector<Eigen::Index> act;
      for (Eigen::Index i = 0; i < m; ++i)
        if (info.nu(i) > 0.0) act.push_back(i);
      MatrixXd B_a(2, static_cast<Eigen::Index>(act.size()));
      for (std::size_t j = 0; j < act.size(); ++j) B_a.col(static_cast<Eigen::Index>(j)) = B.col(act[j]);
      const MatrixXd P_a = llt.solve(B_a);
      const VectorXd v = g - B_a * (B_a.transpose() * P_a).ldlt().solve(P_a.transpose() * g);
      const double q = g.dot(llt.solve(g));
      cancellation = 16.0 * std::numeric_limits<double>::epsilon() * q / std::max(v.dot(llt.solve(v)), 1e-300 * q);
    }
    const double region = 0.5 * x.dot(H * x);
    // And x = coef_g H^-1 g + sum coef_b(i) H^-1 b_i sums terms much longer than x itself where the b's
    // are nearly dependent (huge nu): rounding grows with the ratio of the terms' H-lengths to x's.
    double terms = std::abs(info.coef_g) * std::sqrt(g.dot(llt.solve(g)));
    for (Eigen::Index i = 0; i < m; ++i) terms += std::abs(info.coef_b(i)) * std::sqrt(B.col(i).dot(llt.solve(B.col(i))));
    const double length = std::sqrt(2.0 * region);
    if (length > 0.0) cancellation = std::max(cancellation, 16.0 * std::numeric_limits<double>::epsilon() * (terms / length) * (terms / length));
    EXPECT_LE(region, delta * (1.0 + 1e-8 + cancellation)) << label;  // rounding at a condition number up to 1e4
    EXPECT_NEAR(info.predicted_gain, g.dot(x), 1e-9 * R * gt.norm()) << label;
    ASSERT_EQ(ref.feasible, info.cpo_case != CpoCase::kRecovery) << label;
    if (info.cpo_case == CpoCase::kRecovery) {
      ++infeasible;
      const Eigen::Vector2d y = L.transpose() * x;
      if (ref.nearest < 1e300) {
        // The shortest way: towards the constraints' set's point nearest the origin, on the boundary.
        EXPECT_GT(ref.nearest, R * (1.0 - 1e-9)) << label;
        if (ref.nearest < 100.0 * R) {
          EXPECT_LE((y - R * ref.y_nearest / ref.nearest).norm(), 1e-7 * R) << label;
        } else {
          ++far;  // y* 100 trust radii out: nearly parallel constraints, its direction ill-conditioned
        }
      } else {
        // The half-planes do not meet: the steepest descent of the violated constraints' sum.
        ++empty;
        Eigen::Vector2d v = Eigen::Vector2d::Zero();
        for (Eigen::Index i = 0; i < m; ++i)
          if (c(i) > 0.0) v += bt[static_cast<std::size_t>(i)];
        EXPECT_LE((y + R * v / v.norm()).norm(), 1e-9 * R) << label;
      }
      continue;
    }
    ++feasible;
    double scale = R * gt.norm();
    for (Eigen::Index i = 0; i < m; ++i) scale = std::max(scale, std::abs(c(i)) + R * bt[static_cast<std::size_t>(i)].norm());
    for (Eigen::Index i = 0; i < m; ++i) EXPECT_LE(c(i) + B.col(i).dot(x), 1e-9 * scale) << label << " constraint " << i;
    EXPECT_NEAR(g.dot(x), ref.objective, 1e-8 * R * gt.norm()) << label;
    int active = 0;
    for (Eigen::Index i = 0; i < m; ++i) active += info.nu(i) > 0.0 ? 1 : 0;
    active_two += active >= 2 ? 1 : 0;
  }
  std::printf("[ multi-constraint 2-D ] feasible %d, infeasible %d (no common point %d, nearest point far out %d), two or "
              "more active %d; "
              "per case %d %d %d %d %d %d\n",
              feasible, infeasible, empty, far, active_two, cases[0], cases[1], cases[2], cases[3], cases[4], cases[5]);
  EXPECT_GE(infeasible, 300);
  EXPECT_LE(far, infeasible / 20);
  EXPECT_GE(active_two, 200);
  EXPECT_GE(cases[static_cast<std::size_t>(CpoCase::kInfeasibleDual)], 300);
  EXPECT_GE(cases[static_cast<std::size_t>(CpoCase::kPartlyFeasible)], 300);
  // Wholly feasible by geometry (no constraint's plane cuts the trust region), as for one constraint:
  // rarer among these problems than a zero nu (about 2% of them).
  EXPECT_GE(cases[static_cast<std::size_t>(CpoCase::kWhollyFeasible)], 100);
}

// In 3 to 6 dimensions with up to 4 constraints: the KKT conditions of the returned step.
TEST(CpoMultiStep, StepsSatisfyTheKktConditions) {
  std::mt19937_64 rng(7);
  int checked = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Index n = 3 + k % 4, m = 2 + k % 3;
    const MatrixXd H = random_spd(rng, n, std::pow(10.0, uniform(rng, 0.0, 4.0)));
    const double delta = 0.01;
    const VectorXd g = normal_vector(rng, n);
    const MatrixXd B = MatrixXd::NullaryExpr(n, m, [&]() { return std::normal_distribution<double>()(rng); });
    VectorXd c(m);
    for (Eigen::Index i = 0; i < m; ++i) c(i) = uniform(rng, -0.2, 0.05);
    MultiLinearizedStep info;
    const VectorXd x = solve_linearized_step(H, g, B, c, delta, &info);
    if (info.cpo_case == CpoCase::kRecovery || info.lambda == 0.0) continue;
    ++checked;
    const std::string label = "problem " + std::to_string(k);
    const double scale = g.norm() + B.norm() * info.nu.norm();
    EXPECT_LE((g - B * info.nu - info.lambda * (H * x)).norm(), 1e-8 * scale) << label;  // stationarity
    EXPECT_NEAR(0.5 * x.dot(H * x), delta, 1e-9 * delta) << label;                          // lambda > 0: on the boundary
    for (Eigen::Index i = 0; i < m; ++i) {
      const double slack = c(i) + B.col(i).dot(x);
      EXPECT_GE(info.nu(i), 0.0) << label;
      EXPECT_LE(slack, 1e-9) << label;
      if (info.nu(i) > 0.0) {
        EXPECT_NEAR(slack, 0.0, 1e-8) << label;  // complementary slackness
      }
    }
  }
  EXPECT_GE(checked, 1500);
}

// Degenerate constraints: b_i = 0 satisfied drops out, b_i = 0 violated leaves only the recovery on the
// others; two parallel gradients with different slack behave as the tighter one alone; g parallel to
// an active b gives the nearest feasible point.
TEST(CpoMultiStep, DegenerateConstraints) {
  const MatrixXd H = MatrixXd::Identity(2, 2);
  const VectorXd g = Eigen::Vector2d(1.0, 0.5);
  const double delta = 0.5;  // |x| <= 1
  MatrixXd B(2, 2);
  B << 1.0, 0.0, 0.0, 0.0;  // b_2 = 0
  MultiLinearizedStep info;
  VectorXd x = solve_linearized_step(H, g, B, Eigen::Vector2d(-0.5, -1.0), delta, &info);
  const VectorXd single = solve_linearized_step(H, g, VectorXd(B.col(0)), -0.5, delta);
  EXPECT_EQ(info.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_LE((x - single).norm(), 1e-12);
  // b_2 = 0 with c_2 > 0: infeasible; the recovery moves the first constraint only.
  x = solve_linearized_step(H, g, B, Eigen::Vector2d(0.5, 1.0), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kRecovery);
  EXPECT_NEAR(x(0), -1.0, 1e-12);
  EXPECT_NEAR(x(1), 0.0, 1e-12);
  // Both b = 0 and one violated: no step at all.
  x = solve_linearized_step(H, g, MatrixXd::Zero(2, 2), Eigen::Vector2d(0.5, -1.0), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kNoStep);
  EXPECT_TRUE(x.isZero(0.0));
  // Parallel gradients (b_2 = 2 b_1) with slack 0.5 and 0.6: the second allows b_1^T x <= 0.3, tighter.
  B << 1.0, 2.0, 0.0, 0.0;
  x = solve_linearized_step(H, g, B, Eigen::Vector2d(-0.5, -0.6), delta, &info);
  const VectorXd tighter = solve_linearized_step(H, g, VectorXd(B.col(1)), -0.6, delta);
  EXPECT_NE(info.cpo_case, CpoCase::kInvalid);
  EXPECT_LE((x - tighter).norm(), 1e-9);
  // g parallel to an active b_1, with a second inactive constraint: no gain is left once c_1 is met.
  B << 1.0, 0.0, 0.0, 1.0;
  x = solve_linearized_step(H, VectorXd(Eigen::Vector2d(1.0, 0.0)), B, Eigen::Vector2d(0.3, -0.5), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_NEAR(x(0), -0.3, 1e-12);  // the nearest feasible point
  EXPECT_NEAR(x(1), 0.0, 1e-12);
}

TEST(CpoMultiStep, BadInputIsInvalidNotACrash) {
  MultiLinearizedProblem p;
  p.q = 1.0;
  p.r = VectorXd::Zero(2);
  p.S = MatrixXd::Identity(2, 2);
  p.c = VectorXd::Zero(3);  // sizes disagree
  p.delta = 0.01;
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kInvalid);
  p.c = VectorXd::Constant(2, std::nan(""));
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kInvalid);
  p.c = VectorXd::Zero(9);
  p.r = VectorXd::Zero(9);
  p.S = MatrixXd::Identity(9, 9);  // more than kMaxConstraints
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kInvalid);
}

// The cases by geometry, as for one constraint: partly feasible when a constraint's plane cuts the
// trust region even where the optimum leaves it inactive (nu = 0), wholly feasible when none does.
TEST(CpoMultiStep, CasesFollowTheGeometryOfTheTrustRegion) {
  const MatrixXd H = MatrixXd::Identity(2, 2);
  const VectorXd g = Eigen::Vector2d(1.0, 0.0);
  const double delta = 0.5;  // |x| <= 1; the unconstrained optimum x = (1, 0)
  MatrixXd B(2, 2);
  B << 0.0, -1.0, 1.0, 0.0;  // b_1 = (0, 1): y <= 0.5 cuts the disc; b_2 = (-1, 0): x >= -2 does not
  MultiLinearizedStep info;
  VectorXd x = solve_linearized_step(H, g, B, Eigen::Vector2d(-0.5, -2.0), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_EQ(info.nu(0), 0.0);
  EXPECT_LE((x - Eigen::Vector2d(1.0, 0.0)).norm(), 1e-12);
  x = solve_linearized_step(H, g, B, Eigen::Vector2d(-2.0, -2.0), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kWhollyFeasible);
  EXPECT_LE((x - Eigen::Vector2d(1.0, 0.0)).norm(), 1e-12);
  solve_linearized_step(H, g, B, Eigen::Vector2d(0.25, -2.0), delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kInfeasibleDual);
}

}  // namespace
}  // namespace kerb::algorithms
