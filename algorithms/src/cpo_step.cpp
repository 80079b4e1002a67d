// CPO's linearized step (see cpo_step.hpp).
#include "kerb/algorithms/cpo_step.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace kerb::algorithms {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// A candidate of the dual's minimization over lambda in one region (nu > 0 or nu = 0).
struct Candidate {
  bool exists = false;
  double lambda = 0.0;  // 0: the lambda -> 0 limit (see solve_dual)
  double dual = kInf;   // D(lambda, nu*(lambda))
};

// Minimizes 1/2 (a / lambda + b lambda) + constant over lambda in [lo, hi] (lo >= 0, lo <= hi): the
// unconstrained minimizer sqrt(a / b), projected. With a = 0 and lo = 0 the infimum is the limit
// lambda -> 0 (returned as lambda = 0, dual = constant).
Candidate minimize_region(double a, double b, double constant, double lo, double hi) {
  Candidate out;
  out.exists = true;
  const double free = b > 0.0 ? std::sqrt(a / b) : kInf;
  out.lambda = std::clamp(free, lo, hi);
  if (out.lambda == 0.0) {
    out.dual = constant;
  } else if (std::isinf(out.lambda)) {
    out.exists = false;  // b = 0 and no upper bound: unbounded below only if a < 0, which cannot happen
  } else {
    out.dual = 0.5 * (a / out.lambda + b * out.lambda) + constant;
  }
  return out;
}

LinearizedStep trust_region_step(const LinearizedProblem& p, const LinearizedTolerances& tol, CpoCase which) {
  LinearizedStep out;
  if (p.q <= tol.q_negligible) {
    out.cpo_case = CpoCase::kNoStep;
    out.reason = "the reward gradient is negligible: no step improves the return";
    return out;
  }
  out.cpo_case = which;
  out.coef_g = std::sqrt(2.0 * p.delta / p.q);
  out.lambda = std::sqrt(p.q / (2.0 * p.delta));
  return out;
}

}  // namespace

const char* cpo_case_name(CpoCase c) {
  switch (c) {
    case CpoCase::kRecovery:
      return "recovery";
    case CpoCase::kInfeasibleDual:
      return "infeasible_dual";
    case CpoCase::kPartlyFeasible:
      return "partly_feasible";
    case CpoCase::kWhollyFeasible:
      return "wholly_feasible";
    case CpoCase::kNoConstraint:
      return "no_constraint";
    case CpoCase::kNoStep:
      return "no_step";
    case CpoCase::kInvalid:
      return "invalid";
  }
  return "unknown";
}

bool risk_unmovable(double s, double delta) {
  return !(s >= std::numeric_limits<double>::min()) || !std::isfinite(2.0 * delta / s);
}

bool linearized_feasible(double c, double s, double delta) {
  if (c <= 0.0) return true;
  // c^2 / s > 2 delta, written without the division. s = 0: infeasible for any c > 0, explicitly (for
  // c < 1e-162, c * c underflows to 0 and 0 <= 2 delta * 0 would call it feasible).
  return s > 0.0 && c * c <= 2.0 * delta * s;
}

LinearizedStep solve_linearized_step(const LinearizedProblem& p, const LinearizedTolerances& tol) {
  LinearizedStep out;
  if (!std::isfinite(p.q) || !std::isfinite(p.r) || !std::isfinite(p.s) || !std::isfinite(p.c) ||
      !std::isfinite(p.delta) || !std::isfinite(p.b_norm_sq)) {
    out.reason = "a non-finite q, r, s, c, delta or b^T b";
    return out;
  }
  if (!(p.delta > 0.0)) {
    out.reason = "delta must be > 0";
    return out;
  }
  if (p.q < 0.0 || p.s < 0.0 || p.b_norm_sq < 0.0) {
    out.reason = "q, s or b^T b is negative: H is not positive definite";
    return out;
  }

  const double two_delta = 2.0 * p.delta;
  LinearizedStep step;
  // The constraint is dropped only where no direction moves the linearized risk. A tiny b^T b alone
  // decides nothing: with a badly conditioned H, s can be thousands of times larger, and the trust
  // region then reaches the constraint. For every other s the case analysis below is exact: a tiny s
  // with c < 0 makes B < 0 (case 3), with c > 0 the recovery step.
  if (risk_unmovable(p.s, p.delta)) {
    if (p.c > 0.0) {
      step.cpo_case = CpoCase::kNoStep;
      step.reason = "no direction moves the risk (b^T H^-1 b is 0) while the constraint is violated";
    } else {
      step = trust_region_step(p, tol, CpoCase::kNoConstraint);
    }
  } else {
    const double B = two_delta - p.c * p.c / p.s;
    if (p.c < 0.0 && B < 0.0) {
      step = trust_region_step(p, tol, CpoCase::kWhollyFeasible);
    } else if (p.c >= 0.0 && B < 0.0) {
      // No feasible point: the step that decreases the risk most inside the trust region.
      step.cpo_case = CpoCase::kRecovery;
      step.coef_b = -std::sqrt(two_delta / p.s);
    } else if (p.c >= 0.0 && B <= tol.relative * two_delta) {
      // B = 0: the trust region touches the feasible set in one point, -(c / s) p (the dual's
      // multipliers go to infinity there).
      step.cpo_case = CpoCase::kInfeasibleDual;
      step.coef_b = -p.c / p.s;
      step.lambda = kInf;
      step.nu = kInf;
    } else {
      // Cases 1 and 2: minimize the dual D(lambda, nu) over lambda > 0, nu >= 0. With nu*(lambda) =
      // max(0, (lambda c + r) / s):
      //   region a (nu > 0, lambda c + r > 0): D_a = 1/2 (A / lambda + B lambda) - r c / s,
      //   region b (nu = 0, lambda c + r <= 0): D_b = 1/2 (q / lambda + 2 delta lambda).
      step.cpo_case = p.c >= 0.0 ? CpoCase::kInfeasibleDual : CpoCase::kPartlyFeasible;
      double A = p.q - p.r * p.r / p.s;      // >= 0 by Cauchy-Schwarz in H^-1's inner product
      if (A <= tol.relative * p.q) A = 0.0;  // g parallel to b: rounding would be amplified
      const double q = p.q <= tol.q_negligible ? 0.0 : p.q;
      Candidate a, b;
      const double rc_over_s = p.r * p.c / p.s;
      if (p.c < 0.0) {
        const double split = -p.r / p.c;  // region a: (0, split); region b: [split, inf)
        if (p.r > 0.0) a = minimize_region(A, B, -rc_over_s, 0.0, split);
        b = minimize_region(q, two_delta, 0.0, std::max(split, 0.0), kInf);
      } else if (p.c > 0.0) {
        const double split = -p.r / p.c;  // region a: (split, inf); region b: (0, split]
        a = minimize_region(A, B, -rc_over_s, std::max(split, 0.0), kInf);
        if (p.r < 0.0) b = minimize_region(q, two_delta, 0.0, 0.0, split);
      } else if (p.r > 0.0) {  // c = 0: nu = max(0, r / s) whatever lambda
        a = minimize_region(A, B, 0.0, 0.0, kInf);
      } else {
        b = minimize_region(q, two_delta, 0.0, 0.0, kInf);
      }
      const bool take_a = a.exists && (!b.exists || a.dual <= b.dual);
      if (!a.exists && !b.exists) {
        step.cpo_case = CpoCase::kNoStep;
        step.reason = "the dual has no minimizer (degenerate problem)";
      } else if (take_a) {
        if (a.lambda == 0.0) {
          // A = 0: x_g = (r / s) p, and x -> -(c / s) p as lambda -> 0 (the constraint's foot point).
          step.coef_b = -p.c / p.s;
          step.nu = std::max(0.0, p.r / p.s);  // nu*(lambda) as lambda -> 0
        } else {
          step.lambda = a.lambda;
          step.nu = std::max(0.0, (a.lambda * p.c + p.r) / p.s);
          step.coef_g = 1.0 / a.lambda;
          step.coef_b = -step.nu / a.lambda;
        }
      } else if (b.lambda == 0.0) {
        // q = 0 with the current point feasible: nothing to gain.
        step.cpo_case = CpoCase::kNoStep;
        step.reason = "the reward gradient is negligible: no step improves the return";
      } else {
        step.lambda = b.lambda;
        step.coef_g = 1.0 / b.lambda;
      }
    }
  }
  step.predicted_gain = step.coef_g * p.q + step.coef_b * p.r;
  step.predicted_risk_change = step.coef_g * p.r + step.coef_b * p.s;
  return step;
}

LinearizedStep solve_trust_region_step(double q, double delta, const LinearizedTolerances& tol) {
  LinearizedProblem problem;  // b = 0 and c = 0: no constraint, CPO's case 4
  problem.q = q;
  problem.delta = delta;
  return solve_linearized_step(problem, tol);
}

Eigen::VectorXd solve_linearized_step(const Eigen::MatrixXd& H, const Eigen::VectorXd& g,
                                      const Eigen::VectorXd& b, double c, double delta, LinearizedStep* info,
                                      const LinearizedTolerances& tol) {
  LinearizedStep step;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(g.size());
  // The shape is checked before the factorization: LLT of a non-square H reads out of bounds.
  const bool shaped = H.rows() == H.cols() && H.rows() == g.size() && g.size() == b.size();
  Eigen::LLT<Eigen::MatrixXd> llt;
  if (shaped && H.allFinite()) llt.compute(H);
  if (!shaped || !H.allFinite() || llt.info() != Eigen::Success) {
    step.reason = "H must be square, finite, positive definite and sized like g and b";
  } else {
    const Eigen::VectorXd x_g = llt.solve(g), p = llt.solve(b);
    LinearizedProblem problem;
    problem.q = g.dot(x_g);
    problem.r = g.dot(p);
    problem.s = b.dot(p);
    problem.c = c;
    problem.delta = delta;
    problem.b_norm_sq = b.squaredNorm();
    step = solve_linearized_step(problem, tol);
    // Only a step that moves: a non-finite g or b gives kInvalid with zero coefficients, and 0 * NaN = NaN.
    if (step.moves()) x = step.coef_g * x_g + step.coef_b * p;
  }
  if (info != nullptr) *info = step;
  return x;
}

}  // namespace kerb::algorithms
