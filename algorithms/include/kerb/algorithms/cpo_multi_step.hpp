// CPO's linearized step with m constraints (Achiam et al. 2017, Sec. 6.1, for several costs):
//
//   maximize g^T x  subject to  c_i + b_i^T x <= 0 (i = 1..m)  and  1/2 x^T H x <= delta,
//
// through q = g^T H^-1 g, r = B^T H^-1 g, S = B^T H^-1 B (B = [b_1 .. b_m]). The Lagrangian
// g^T x - nu^T (c + B^T x) - lambda (1/2 x^T H x - delta) gives x = (1/lambda) H^-1 (g - B nu) and the dual
// D(lambda, nu) = (q - 2 nu^T r + nu^T S nu) / (2 lambda) - nu^T c + lambda delta over lambda > 0, nu >= 0.
// With the active constraints A fixed (nu_i = 0 outside A), nu_A = S_AA^-1 (r_A + lambda c_A) and
// D = 1/2 (A_A / lambda + B_A lambda) + const, A_A = q - r_A^T S_AA^-1 r_A, B_A = 2 delta - c_A^T S_AA^-1 c_A,
// minimized at lambda_A = sqrt(A_A / B_A): for m = 1 the closed form of cpo_step.hpp. The solver tries
// every active set (m is small) and returns the one whose point satisfies the KKT conditions, which for
// this convex problem is the optimum. It is infeasible iff the point of the constraints' set nearest the
// origin in H's metric, x* = -H^-1 B nu* (nu* = argmin_{nu >= 0} 1/2 nu^T S nu - nu^T c), lies outside the
// trust region, 1/2 nu*^T S nu* > delta (for m = 1: c^2 / s > 2 delta, docs/paper.md erratum 1); the
// recovery step is then x* scaled onto the trust region's boundary, the shortest way towards
// feasibility (for m = 1 CPO's -sqrt(2 delta / s) H^-1 b). Where no point meets every constraint (more
// constraints than parameters) it lowers the violated constraints' sum instead. An active set whose
// b's span g (possible when the b's span the whole space) has its optimum at lambda -> 0: the point of
// the active constraints' plane nearest the origin, if the trust region holds it.
#pragma once

#include <Eigen/Core>

#include "kerb/algorithms/cpo_step.hpp"

namespace kerb::algorithms {

/// Most constraints the m-constraint solver takes (it tries all 2^m active sets).
inline constexpr int kMaxConstraints = 8;

/// The scalars of one m-constraint linearized problem.
struct MultiLinearizedProblem {
  double q = 0.0;     ///< g^T H^-1 g (>= 0)
  Eigen::VectorXd r;  ///< B^T H^-1 g, one per constraint
  Eigen::MatrixXd S;  ///< B^T H^-1 B (m x m, positive semidefinite)
  Eigen::VectorXd c;  ///< constraint values at the current policy, J_risk_i - d_i
  double delta = 0.0;  ///< trust-region size (> 0)
};

/// The solution: x = coef_g H^-1 g + sum_i coef_b(i) H^-1 b_i.
struct MultiLinearizedStep {
  CpoCase cpo_case = CpoCase::kInvalid;  ///< recovery, infeasible_dual (some c_i >= 0), partly_feasible,
                                         ///< wholly_feasible, no_constraint (S = 0), no_step, invalid
  double coef_g = 0.0;                   ///< weight of H^-1 g
  Eigen::VectorXd coef_b;                ///< weights of H^-1 b_i
  double lambda = 0.0;                   ///< the trust region's multiplier (0 where not defined)
  Eigen::VectorXd nu;                    ///< the constraints' multipliers (>= 0)
  double predicted_gain = 0.0;           ///< g^T x
  Eigen::VectorXd predicted_risk_change;  ///< B^T x, one per constraint
  const char* reason = "";               ///< why there is no step; "" otherwise
  /// True when the step moves the parameters.
  bool moves() const { return coef_g != 0.0 || (coef_b.size() > 0 && !coef_b.isZero(0.0)); }
};

/// A single-constraint step in the m-constraint form (m = 1).
MultiLinearizedStep as_multi(const LinearizedStep& step);

/// True unless the m-constraint problem is infeasible: 1/2 nu*^T S nu* > delta (see the file comment).
/// With m = 1 it is linearized_feasible(c, s, delta).
bool linearized_feasible(const Eigen::VectorXd& c, const Eigen::MatrixXd& S, double delta);

/// Parallel CPO's planned recovery (no learner feasible) with m constraints: the step -sqrt(2 delta / s_v)
/// H^-1 b_v, b_v the sum of the b_i of the constraints violated in `problem` (c_i > 0; all of them when
/// none is) and s_v = 1_v^T S 1_v, on the trust region's boundary; with m = 1 CPO's recovery
/// -sqrt(2 delta / s) H^-1 b to the bit. kNoStep when no direction moves those constraints.
MultiLinearizedStep planned_recovery_step(const MultiLinearizedProblem& problem);

/// Solves the m-constraint problem (1 <= m <= kMaxConstraints). With m = 1 it returns exactly what
/// solve_linearized_step(LinearizedProblem) does, to the bit. Never divides by zero; a non-finite or
/// ill-shaped input gives kInvalid.
MultiLinearizedStep solve_linearized_step(const MultiLinearizedProblem& problem,
                                          const LinearizedTolerances& tol = {});

/// The same for an explicit problem with a dense positive definite H and the constraints' gradients as
/// the columns of B (tests and small problems); returns the step x.
Eigen::VectorXd solve_linearized_step(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::MatrixXd& B,
                                      const Eigen::VectorXd& c, double delta, MultiLinearizedStep* info = nullptr,
                                      const LinearizedTolerances& tol = {});

}  // namespace kerb::algorithms
