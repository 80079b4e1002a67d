// CPO's linearized step with m constraints (see cpo_multi_step.hpp).
#include "kerb/algorithms/cpo_multi_step.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace kerb::algorithms {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kKktRelative = 1e-9;  // slack of the KKT checks, relative to the quantities' scale

Eigen::MatrixXd sub_matrix(const Eigen::MatrixXd& S, const std::vector<Eigen::Index>& a) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(a.size()), static_cast<Eigen::Index>(a.size()));
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < a.size(); ++j) out(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = S(a[i], a[j]);
  return out;
}

Eigen::VectorXd sub_vector(const Eigen::VectorXd& v, const std::vector<Eigen::Index>& a) {
  Eigen::VectorXd out(static_cast<Eigen::Index>(a.size()));
  for (std::size_t i = 0; i < a.size(); ++i) out(static_cast<Eigen::Index>(i)) = v(a[i]);
  return out;
}

// A factorization of S_AA, or nothing when S_AA is singular to working precision (its constraints'
// gradients are dependent in H^-1's metric; another active set then holds the optimum).
struct Factor {
  bool ok = false;
  Eigen::FullPivLU<Eigen::MatrixXd> lu;
};
Factor factor(const Eigen::MatrixXd& S_AA) {
  Factor f;
  f.lu.setThreshold(1e-12);
  f.lu.compute(S_AA);
  f.ok = f.lu.isInvertible();
  return f;
}

// The constraints some direction moves (S_ii not zero or subnormal); `stuck` is set when one that no
// direction moves is violated (the problem is then infeasible). Satisfied unmovable ones drop out.
std::vector<Eigen::Index> movable_constraints(const Eigen::MatrixXd& S, const Eigen::VectorXd& c, bool& stuck) {
  std::vector<Eigen::Index> movable;
  stuck = false;
  for (Eigen::Index i = 0; i < c.size(); ++i) {
    if (S(i, i) >= std::numeric_limits<double>::min()) {
      movable.push_back(i);
    } else if (c(i) > 0.0) {
      stuck = true;
    }
  }
  return movable;
}

// The members of `from` picked by the bits of `bits`: one active set of the 2^|from|.
std::vector<Eigen::Index> active_set(unsigned bits, const std::vector<Eigen::Index>& from) {
  std::vector<Eigen::Index> a;
  for (std::size_t j = 0; j < from.size(); ++j)
    if (bits & (1u << j)) a.push_back(from[j]);
  return a;
}

// argmin_{nu >= 0} 1/2 nu^T S nu - nu^T t over the constraints `movable`, by trying every active set:
// the one whose nu is >= 0 and whose gradient S nu - t is >= 0 off the set (KKT; the objective is
// convex). Returns false when no set qualifies (the objective is unbounded below: S's null space).
bool nonnegative_qp(const Eigen::MatrixXd& S, const Eigen::VectorXd& t, const std::vector<Eigen::Index>& movable,
                    Eigen::VectorXd& nu) {
  const Eigen::Index m = S.rows();
  const double scale = std::max({t.cwiseAbs().maxCoeff(), S.cwiseAbs().maxCoeff(), 1e-300});
  const double slack = kKktRelative * scale;
  double best = kInf;
  bool found = false;
  Eigen::VectorXd candidate(m);
  const auto k = static_cast<unsigned>(movable.size());
  for (unsigned bits = 0; bits < (1u << k); ++bits) {
    const std::vector<Eigen::Index> a = active_set(bits, movable);
    candidate.setZero();
    if (!a.empty()) {
      const Factor f = factor(sub_matrix(S, a));
      if (!f.ok) continue;
      const Eigen::VectorXd nu_a = f.lu.solve(sub_vector(t, a));
      if (!nu_a.allFinite() || nu_a.minCoeff() < -slack) continue;
      for (std::size_t i = 0; i < a.size(); ++i) candidate(a[i]) = std::max(0.0, nu_a(static_cast<Eigen::Index>(i)));
    }
    const Eigen::VectorXd gradient = S * candidate - t;
    bool kkt = true;
    for (const Eigen::Index i : movable) kkt = kkt && (candidate(i) > 0.0 || gradient(i) >= -slack);
    if (!kkt) continue;
    const double value = 0.5 * candidate.dot(S * candidate) - candidate.dot(t);
    if (value < best) {
      best = value;
      nu = candidate;
      found = true;
    }
  }
  return found;
}


}  // namespace

MultiLinearizedStep as_multi(const LinearizedStep& s) {
  MultiLinearizedStep out;
  out.cpo_case = s.cpo_case;
  out.coef_g = s.coef_g;
  out.coef_b = Eigen::VectorXd::Constant(1, s.coef_b);
  out.lambda = s.lambda;
  out.nu = Eigen::VectorXd::Constant(1, s.nu);
  out.predicted_gain = s.predicted_gain;
  out.predicted_risk_change = Eigen::VectorXd::Constant(1, s.predicted_risk_change);
  out.reason = s.reason;
  return out;
}

bool linearized_feasible(const Eigen::VectorXd& c, const Eigen::MatrixXd& S, double delta) {
  const Eigen::Index m = c.size();
  if (m == 1) return linearized_feasible(c(0), S(0, 0), delta);
  bool stuck = false;
  const std::vector<Eigen::Index> movable = movable_constraints(S, c, stuck);
  if (stuck) return false;  // violated, and no direction moves it
  Eigen::VectorXd nu = Eigen::VectorXd::Zero(m);
  if (!nonnegative_qp(S, c, movable, nu)) return false;
  return 0.5 * nu.dot(S * nu) <= delta;
}

MultiLinearizedStep planned_recovery_step(const MultiLinearizedProblem& p) {
  const Eigen::Index m = p.c.size();
  MultiLinearizedStep out;
  out.coef_b = Eigen::VectorXd::Zero(std::max<Eigen::Index>(m, 0));
  out.nu = out.coef_b;
  out.predicted_risk_change = out.coef_b;
  if (m < 1 || p.S.rows() != m || p.S.cols() != m || p.r.size() != m || !p.S.allFinite() || !p.c.allFinite() ||
      !p.r.allFinite() || !(p.delta > 0.0)) {
    out.reason = "the recovery's problem is ill-shaped or not finite";
    return out;
  }
  Eigen::VectorXd v = (p.c.array() > 0.0).cast<double>().matrix();
  if (v.isZero(0.0)) v.setOnes();
  const double s_v = m == 1 ? p.S(0, 0) : v.dot(p.S * v);
  if (risk_unmovable(s_v, p.delta)) {
    out.cpo_case = CpoCase::kNoStep;
    out.reason = "recovery planned but no direction moves the risk (b^T H^-1 b is 0)";
    return out;
  }
  out.cpo_case = CpoCase::kRecovery;
  out.coef_b = -std::sqrt(2.0 * p.delta / s_v) * v;
  out.predicted_gain = out.coef_b.dot(p.r);
  out.predicted_risk_change = p.S * out.coef_b;
  if (m == 1) {  // as CPO's single-constraint code computes them
    out.predicted_gain = out.coef_b(0) * p.r(0);
    out.predicted_risk_change(0) = out.coef_b(0) * p.S(0, 0);
  }
  return out;
}

MultiLinearizedStep solve_linearized_step(const MultiLinearizedProblem& p, const LinearizedTolerances& tol) {
  const Eigen::Index m = p.c.size();
  MultiLinearizedStep out;
  out.coef_b = Eigen::VectorXd::Zero(std::max<Eigen::Index>(m, 0));
  out.nu = out.coef_b;
  out.predicted_risk_change = out.coef_b;
  if (m < 1 || m > kMaxConstraints || p.r.size() != m || p.S.rows() != m || p.S.cols() != m) {
    out.reason = "the problem's sizes do not fit together (1 to 8 constraints)";
    return out;
  }
  if (m == 1) {
    LinearizedProblem one;
    one.q = p.q;
    one.r = p.r(0);
    one.s = p.S(0, 0);
    one.c = p.c(0);
    one.delta = p.delta;
    one.b_norm_sq = 0.0;  // not used to decide: the cases read s
    return as_multi(solve_linearized_step(one, tol));
  }
  if (!std::isfinite(p.q) || !p.r.allFinite() || !p.S.allFinite() || !p.c.allFinite() || !std::isfinite(p.delta)) {
    out.reason = "a non-finite q, r, S, c or delta";
    return out;
  }
  if (!(p.delta > 0.0)) {
    out.reason = "delta must be > 0";
    return out;
  }
  if (p.q < 0.0 || p.S.diagonal().minCoeff() < 0.0) {
    out.reason = "q or a diagonal entry of S is negative: H is not positive definite";
    return out;
  }
  const double two_delta = 2.0 * p.delta;

  // Constraints no direction moves (S_ii = 0, b_i = 0): satisfied ones drop out; a violated one makes
  // the problem infeasible, and the recovery works on the others.
  bool stuck = false;
  const std::vector<Eigen::Index> movable = movable_constraints(p.S, p.c, stuck);

  auto finish = [&](MultiLinearizedStep& s) {
    s.predicted_gain = s.coef_g * p.q + s.coef_b.dot(p.r);
    s.predicted_risk_change = s.coef_g * p.r + p.S * s.coef_b;
    return s;
  };

  // Feasibility: the constraints' point nearest the origin, x* = -H^-1 B nu*.
  Eigen::VectorXd nu_star = Eigen::VectorXd::Zero(m);
  const bool bounded = nonnegative_qp(p.S, p.c, movable, nu_star);
  const double foot = 0.5 * nu_star.dot(p.S * nu_star);  // 1/2 x*^T H x*
  if (stuck || !bounded || foot > p.delta) {
    out.cpo_case = CpoCase::kRecovery;
    if (bounded && foot > 0.0) {
      // The recovery step: x* scaled onto the trust region's boundary.
      out.coef_b = -std::sqrt(p.delta / foot) * nu_star;
      return finish(out);
    }
    // No point meets every movable constraint at all (their half-spaces do not meet; possible only
    // with more constraints than parameters): the step that lowers the violated constraints' sum
    // most inside the trust region, -sqrt(2 delta / s_v) H^-1 b_v with b_v the sum of their b_i.
    Eigen::VectorXd violated = Eigen::VectorXd::Zero(m);
    for (const Eigen::Index i : movable) violated(i) = p.c(i) > 0.0 ? 1.0 : 0.0;
    const double s_v = violated.dot(p.S * violated);
    if (risk_unmovable(s_v, p.delta)) {
      out.cpo_case = CpoCase::kNoStep;
      out.reason = "infeasible, and no direction moves the violated constraints";
      return out;
    }
    out.coef_b = -std::sqrt(two_delta / s_v) * violated;
    return finish(out);
  }

  if (movable.empty()) {  // every constraint satisfied and immovable: TRPO's step
    if (p.q <= tol.q_negligible) {
      out.cpo_case = CpoCase::kNoStep;
      out.reason = "the reward gradient is negligible: no step improves the return";
      return out;
    }
    out.cpo_case = CpoCase::kNoConstraint;
    out.coef_g = std::sqrt(two_delta / p.q);
    out.lambda = std::sqrt(p.q / two_delta);
    return finish(out);
  }

  const bool violated = p.c.maxCoeff() >= 0.0;
  // The cases as for one constraint (cpo_step.hpp), by geometry rather than by the multipliers: wholly
  // feasible when no constraint's plane cuts the trust region (c_i < 0 and 2 delta - c_i^2 / S_ii < 0 for
  // each movable one), partly feasible when one does, infeasible-dual when some c_i >= 0.
  bool wholly = !violated;
  for (const Eigen::Index i : movable) wholly = wholly && two_delta - p.c(i) * p.c(i) / p.S(i, i) < 0.0;
  const CpoCase feasible_case =
      violated ? CpoCase::kInfeasibleDual : (wholly ? CpoCase::kWhollyFeasible : CpoCase::kPartlyFeasible);
  if (p.q <= tol.q_negligible) {
    if (!violated) {
      out.cpo_case = CpoCase::kNoStep;
      out.reason = "the reward gradient is negligible: no step improves the return";
      return out;
    }
    out.cpo_case = CpoCase::kInfeasibleDual;  // nothing to gain: the nearest feasible point
    out.coef_b = -nu_star;
    out.nu = nu_star;
    return finish(out);
  }

  // The dual over every active set A of the movable constraints; the candidate meeting the KKT
  // conditions with the lowest dual value is the optimum.
  const double scale = std::max({p.r.cwiseAbs().maxCoeff(), p.c.cwiseAbs().maxCoeff(), std::sqrt(p.q), 1e-300});
  const double slack = kKktRelative * scale;
  double best = kInf;
  const auto k = static_cast<unsigned>(movable.size());
  for (unsigned bits = 0; bits < (1u << k); ++bits) {
    const std::vector<Eigen::Index> a = active_set(bits, movable);
    double lambda = 0.0;
    Eigen::VectorXd nu = Eigen::VectorXd::Zero(m);
    if (a.empty()) {
      lambda = std::sqrt(p.q / two_delta);
    } else {
      const Factor f = factor(sub_matrix(p.S, a));
      if (!f.ok) continue;
      const Eigen::VectorXd r_a = sub_vector(p.r, a), c_a = sub_vector(p.c, a);
      const Eigen::VectorXd sr = f.lu.solve(r_a), sc = f.lu.solve(c_a);
      const double A = p.q - r_a.dot(sr), B = two_delta - c_a.dot(sc);
      if (!(A > tol.relative * p.q)) {
        // g in the span of the b_A (A = 0): the limit lambda -> 0, where g = B_A nu_A (nu_A = S_AA^-1 r_A)
        // and every x on the active constraints' plane gains the same; the plane's point nearest the
        // origin, x = -H^-1 B_A S_AA^-1 c_A, if it lies in the trust region (B >= 0). Dual value -nu^T c.
        if (!(B >= 0.0) || !sr.allFinite() || sr.minCoeff() < -slack) continue;
        Eigen::VectorXd nu0 = Eigen::VectorXd::Zero(m), coef = Eigen::VectorXd::Zero(m);
        for (std::size_t i = 0; i < a.size(); ++i) {
          nu0(a[i]) = std::max(0.0, sr(static_cast<Eigen::Index>(i)));
          coef(a[i]) = -sc(static_cast<Eigen::Index>(i));
        }
        const Eigen::VectorXd change0 = p.S * coef;
        bool ok = true;
        for (Eigen::Index i = 0; i < m; ++i) ok = ok && p.c(i) + change0(i) <= slack;
        const double dual0 = -nu0.dot(p.c);
        if (ok && dual0 < best) {
          best = dual0;
          out.lambda = 0.0;
          out.nu = nu0;
          out.coef_g = 0.0;
          out.coef_b = coef;
          out.cpo_case = violated ? CpoCase::kInfeasibleDual : CpoCase::kPartlyFeasible;
        }
        continue;
      }
      if (!(B > 0.0)) continue;
      lambda = std::sqrt(A / B);
      const Eigen::VectorXd nu_a = sr + lambda * sc;
      if (!nu_a.allFinite() || nu_a.minCoeff() < -slack) continue;
      for (std::size_t i = 0; i < a.size(); ++i) nu(a[i]) = std::max(0.0, nu_a(static_cast<Eigen::Index>(i)));
    }
    // Primal feasibility of every constraint: c_i + b_i^T x <= 0 with x = (H^-1 g - H^-1 B nu) / lambda.
    const Eigen::VectorXd change = (p.r - p.S * nu) / lambda;
    bool kkt = true;
    for (Eigen::Index i = 0; i < m; ++i) kkt = kkt && p.c(i) + change(i) <= slack;
    if (!kkt) continue;
    const double dual = (p.q - 2.0 * nu.dot(p.r) + nu.dot(p.S * nu)) / (2.0 * lambda) - nu.dot(p.c) + lambda * p.delta;
    if (dual < best) {
      best = dual;
      out.lambda = lambda;
      out.nu = nu;
      out.coef_g = 1.0 / lambda;
      out.coef_b = -nu / lambda;
      out.cpo_case = feasible_case;
    }
  }
  if (!(best < kInf)) {
    // Only a degenerate set remains (g in the span of the active b's): the optimum is the limit
    // lambda -> 0, the nearest feasible point, where the reward gradient has nothing left to gain.
    out.cpo_case = violated ? CpoCase::kInfeasibleDual : CpoCase::kNoStep;
    if (!violated) {
      out.reason = "the reward gradient lies in the constraints' span: no feasible step improves it";
      return out;
    }
    out.coef_b = -nu_star;
    out.nu = nu_star;
  }
  return finish(out);
}

Eigen::VectorXd solve_linearized_step(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::MatrixXd& B,
                                      const Eigen::VectorXd& c, double delta, MultiLinearizedStep* info,
                                      const LinearizedTolerances& tol) {
  MultiLinearizedStep step;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(g.size());
  const bool shaped = H.rows() == H.cols() && H.rows() == g.size() && B.rows() == g.size() && B.cols() == c.size();
  Eigen::LLT<Eigen::MatrixXd> llt;
  if (shaped && H.allFinite()) llt.compute(H);
  if (!shaped || !H.allFinite() || llt.info() != Eigen::Success) {
    step.reason = "H must be square, finite, positive definite and sized like g and B";
  } else {
    const Eigen::VectorXd x_g = llt.solve(g);
    const Eigen::MatrixXd P = llt.solve(B);
    MultiLinearizedProblem problem;
    problem.q = g.dot(x_g);
    problem.r = P.transpose() * g;
    problem.S = B.transpose() * P;
    problem.S = 0.5 * (problem.S + problem.S.transpose());
    problem.c = c;
    problem.delta = delta;
    step = solve_linearized_step(problem, tol);
    if (step.moves()) x = step.coef_g * x_g + P * step.coef_b;
  }
  if (info != nullptr) *info = step;
  return x;
}

}  // namespace kerb::algorithms
