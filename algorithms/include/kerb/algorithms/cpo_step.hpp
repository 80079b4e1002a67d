// CPO's linearized step (Achiam et al. 2017, Sec. 6.1 and Appendix 10.2), as a pure function of the
// problem's scalars, independent of any network:
//
//   maximize g^T x  subject to  c + b^T x <= 0  and  1/2 x^T H x <= delta,
//
// g the gradient of the reward surrogate (ascent), b the gradient of the risk surrogate, c = J_risk -
// d_limit, H the Fisher matrix (positive definite). With x_g = H^-1 g and p = H^-1 b, the solution is
// x = coef_g x_g + coef_b p, and it depends only on q = g^T x_g, r = g^T p, s = b^T p, c, delta and
// whether s is zero. The dual is derived for this MAXIMIZATION form
// (docs/paper.md, "CPO as the reference implementations compute it"): nu*(lambda) = max(0, (lambda c + r) /
// s), with a PLUS; the appendix's formulas are for the loss form and give wrong steps in cases 1 and 2 when
// fed an ascent gradient.
#pragma once

#include <Eigen/Core>

namespace kerb::algorithms {

/// Which branch of CPO's case analysis produced a step (the reference implementations' numbering).
enum class CpoCase : int {
  kRecovery = 0,        ///< c >= 0 and B < 0: infeasible; recovery step -sqrt(2 delta / s) p
  kInfeasibleDual = 1,  ///< c >= 0 and B >= 0: infeasible now, the trust region reaches feasibility
  kPartlyFeasible = 2,  ///< c < 0 and B >= 0: the constraint cuts the trust region
  kWhollyFeasible = 3,  ///< c < 0 and B < 0: the whole trust region is feasible; trust-region step
  kNoConstraint = 4,    ///< s = 0 and c <= 0: no direction moves the risk; trust-region step
  kNoStep = 5,          ///< no step: s = 0 with c > 0, or g negligible where only g could move
  kInvalid = 6,         ///< a non-finite or out-of-range input: no step
};

/// Short lower-case name of a case ("recovery", "infeasible_dual", ...), for logs.
const char* cpo_case_name(CpoCase c);

/// The scalars of one linearized problem.
struct LinearizedProblem {
  double q = 0.0;          ///< g^T H^-1 g (>= 0)
  double r = 0.0;          ///< g^T H^-1 b
  double s = 0.0;          ///< b^T H^-1 b (>= 0)
  double c = 0.0;          ///< constraint value at the current policy, J_risk - d_limit
  double delta = 0.0;      ///< trust-region size: 1/2 x^T H x <= delta (> 0)
  double b_norm_sq = 0.0;  ///< b^T b (checked for sign and finiteness; the cases decide on s)
};

/// Thresholds of the degenerate cases.
struct LinearizedTolerances {
  double q_negligible = 1e-16;  ///< q at or below this: the reward gradient is zero for the step
  double relative = 1e-12;  ///< A = q - r^2 / s at or below relative * q: g is parallel to b in H's metric
};

/// The solution of one linearized problem: x = coef_g H^-1 g + coef_b H^-1 b.
struct LinearizedStep {
  CpoCase cpo_case = CpoCase::kInvalid;  ///< the branch taken
  double coef_g = 0.0;                   ///< weight of x_g = H^-1 g
  double coef_b = 0.0;                   ///< weight of p = H^-1 b
  double lambda = 0.0;                   ///< the trust region's multiplier lambda* (0 where not defined)
  double nu = 0.0;                       ///< the constraint's multiplier nu* (0 where not defined)
  double predicted_gain = 0.0;           ///< g^T x, the linearized reward improvement
  double predicted_risk_change = 0.0;    ///< b^T x, the linearized change of the risk surrogate
  const char* reason = "";               ///< why there is no step (kNoStep, kInvalid); "" otherwise
  /// True when the step moves the parameters.
  bool moves() const { return coef_g != 0.0 || coef_b != 0.0; }
};

/// True when no direction moves the linearized risk: s = b^T H^-1 b (the trust region reaches a risk
/// change of sqrt(2 delta s)) is zero, subnormal, or so small that 2 delta / s overflows. The one test
/// that drops a constraint; b^T b alone decides nothing.
bool risk_unmovable(double s, double delta);

/// True unless the linearized problem is infeasible: infeasible iff c > 0 and c^2 / s > 2 delta (the
/// risk c + b^T x can reach at best c - sqrt(2 delta s) inside the trust region). docs/paper.md, erratum
/// 1: the paper's sentence states this case inverted and drops the factor 2. With s = 0 (no direction
/// moves the risk) only c <= 0 is feasible.
bool linearized_feasible(double c, double s, double delta);

/// Solves the linearized problem: the case analysis, the dual (lambda*, nu*) in cases 1 and 2, the
/// recovery step in case 0, the trust-region step in cases 3 and 4, and the guards (s = 0 with c > 0,
/// negligible g, g parallel to b, B = 0, non-finite input: no division by zero, ever). The constraint
/// is dropped only where s = b^T H^-1 b is zero or subnormal, never on b^T b alone (the reference
/// implementations drop it for b^T b <= 1e-8, safety-starter-agents, or 1e-6, omnisafe, which with a
/// badly conditioned H ignores a constraint the trust region reaches).
LinearizedStep solve_linearized_step(const LinearizedProblem& problem, const LinearizedTolerances& tol = {});

/// TRPO's step (Schulman et al. 2015, Appendix C): maximize g^T x subject to 1/2 x^T H x <= delta alone,
/// x = sqrt(2 delta / q) H^-1 g. It is CPO's case 4 ("no_constraint") for the same q and delta, and
/// solved by it: no step when q is negligible or an input is not finite.
LinearizedStep solve_trust_region_step(double q, double delta, const LinearizedTolerances& tol = {});

/// The same for an explicit problem with a dense positive definite H (tests and small problems):
/// solves H x_g = g and H p = b by Cholesky, forms q, r, s and returns the step x itself.
Eigen::VectorXd solve_linearized_step(const Eigen::MatrixXd& H, const Eigen::VectorXd& g,
                                      const Eigen::VectorXd& b, double c, double delta,
                                      LinearizedStep* info = nullptr, const LinearizedTolerances& tol = {});

}  // namespace kerb::algorithms
