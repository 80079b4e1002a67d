// Tests of CPO's linearized step (cpo_step.hpp): the worked example of docs/paper.md,
// the feasibility rule (docs/paper.md, erratum 1), the guards, the sign trap, and thousands of random
// problems checked against references that never use the solver's case analysis: a dense brute force on the
// circle for n = 2 and a bisection on the constraint's multiplier for n = 3..6.
#include "kerb/algorithms/cpo_step.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

namespace kerb::algorithms {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Tolerances of the random sweeps. The solver's own rounding, with H's condition number up to 1e6, is
// about cond * eps ~ 2e-10 relative (the sweeps print the worst errors seen); the references are more
// accurate than that (the brute force ends on exact circle-line intersections or a golden-section search,
// the bisection on a root found to the last bit). The thresholds leave a factor >= 10 above the worst
// observed error and stay far below any modelling error (a wrong case, a wrong multiplier: >= 1e-3).
// Cases 1 and 2 add 16 eps q / A for the rounding of A = q - r^2 / s (see check_problem).
constexpr double kFeasibleTol =
    1e-9;  // c + b^T x <= tol (|c| + sqrt(2 delta s)); 1/2 x^T H x <= (1 + tol) delta
constexpr double kObjectiveTol2d = 1e-7;  // |g^T x - brute force| <= tol sqrt(2 delta q) (n = 2)
constexpr double kObjectiveTolNu = 1e-8;  // |g^T x - bisection| <= tol sqrt(2 delta q) (n = 3..6)
constexpr double kStepTol = 1e-6;         // |x - x_ref|_H <= tol sqrt(2 delta), unique optimum only
constexpr double kKktTol = 1e-7;          // the KKT residuals, relative to the size of their terms

// ---------------------------------------------------------------------------------------------------
// Random problems.

double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

int pick(std::mt19937_64& rng, int count) {
  return std::uniform_int_distribution<int>(0, count - 1)(rng);
}

VectorXd normal_vector(std::mt19937_64& rng, Eigen::Index n) {
  std::normal_distribution<double> normal;
  VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) v(i) = normal(rng);
  return v;
}

// H = Q diag(d) Q^T with Q a random rotation, d log-spaced over [scale, scale * cond] (both ends taken),
// and its inverse Q diag(1 / d) Q^T, computed independently of any factorization of H.
void random_spd(std::mt19937_64& rng, Eigen::Index n, double cond, MatrixXd& H, MatrixXd& H_inv) {
  MatrixXd m(n, n);
  for (Eigen::Index j = 0; j < n; ++j) m.col(j) = normal_vector(rng, n);
  const MatrixXd Q = Eigen::HouseholderQR<MatrixXd>(m).householderQ();
  const double scale = std::pow(10.0, uniform(rng, -2.0, 2.0));
  VectorXd d(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double t = i == 0 ? 0.0 : i == n - 1 ? 1.0 : uniform(rng, 0.0, 1.0);
    d(i) = scale * std::pow(cond, t);
  }
  H = Q * d.asDiagonal() * Q.transpose();
  H = (0.5 * (H + H.transpose())).eval();
  H_inv = Q * d.cwiseInverse().asDiagonal() * Q.transpose();
  H_inv = (0.5 * (H_inv + H_inv.transpose())).eval();
}

// What a generated problem is built to exercise. `range` (for the kinds that draw it) places c relative to
// S = sqrt(2 delta s), the most the risk can move inside the trust region: 2: -S < c < 0 (the constraint
// cuts the region), 3: c < -S (wholly feasible), 1: 0 < c < S (reachable), 0: c > S (infeasible).
enum class Kind : int {
  kCut,            // case 2
  kFar,            // case 3
  kReach,          // case 1
  kTooFar,         // case 0
  kTinyBInactive,  // b^T b < 1e-9, c < -S: case 3 (the whole trust region is feasible)
  kTinyBActive,    // b^T b < 1e-9, -S < c <= 0 (c = 0 and c ~ -1e-12 included): cases 1 and 2, the
                   // constraint kept (the reference implementations drop it here)
  kTinyBViolated,  // b^T b < 1e-9, c > 0: case 1 where the trust region reaches feasibility, else 0
  kSmallS,         // b^T b ~ 1e-8 (s ~ 0), random range
  kCZero,          // c = 0 exactly: case 1
  kCTinyNegative,  // c ~ -1e-12: case 2
  kCTinyPositive,  // c ~ +1e-12: case 1
  kROrthogonal,    // r ~ 0 (g orthogonal to b in H^-1's metric), random range
  kParallelPlus,   // g = k b, k > 0, random range
  kParallelMinus,  // g = -k b, k > 0, random range
  kGZero,          // g = 0, random range
  kBoundaryPlus,   // c = +S: the trust region touches the feasible set in one point
  kBoundaryMinus,  // c = -S: the constraint's plane touches the trust region
  kBZeroFeasible,  // b = 0 (s = 0), c <= 0: case 4, the constraint moves with no direction
  kBZeroViolated,  // b = 0, c > 0: no step
  kCount,
};
constexpr int kKindCount = static_cast<int>(Kind::kCount);

const char* kind_name(Kind kind) {
  static constexpr std::array<const char*, kKindCount> kNames = {
      "cut",           "far",           "reach",         "too_far",        "tiny_b_inactive",
      "tiny_b_active", "tiny_b_viol",   "small_s",       "c_zero",         "c_tiny_neg",
      "c_tiny_pos",    "r_orthogonal",  "parallel_plus", "parallel_minus", "g_zero",
      "boundary_plus", "boundary_minus", "b_zero_feasible", "b_zero_violated"};
  return kNames[static_cast<std::size_t>(kind)];
}

struct Generated {
  MatrixXd H, H_inv;
  VectorXd g, b;
  double c = 0.0, delta = 0.0, cond = 1.0;
  Kind kind = Kind::kCut;
  int range = -1;
};

double c_in_range(std::mt19937_64& rng, int range, double S) {
  switch (range) {
    case 0:
      return uniform(rng, 1.02, 10.0) * S;
    case 1:
      return uniform(rng, 0.02, 0.98) * S;
    case 2:
      return -uniform(rng, 0.02, 0.98) * S;
    default:
      return -uniform(rng, 1.02, 10.0) * S;
  }
}

Generated generate(std::mt19937_64& rng, Eigen::Index n, Kind kind) {
  Generated p;
  p.kind = kind;
  const int tier = pick(rng, 4);  // well, moderately and badly conditioned, and exactly 1e6
  p.cond = tier == 0   ? std::pow(10.0, uniform(rng, 0.0, 1.0))
           : tier == 1 ? std::pow(10.0, uniform(rng, 1.0, 3.0))
           : tier == 2 ? std::pow(10.0, uniform(rng, 3.0, 6.0))
                       : 1e6;
  random_spd(rng, n, p.cond, p.H, p.H_inv);
  p.delta = std::pow(10.0, uniform(rng, -3.0, 0.0));
  p.g = normal_vector(rng, n) * std::pow(10.0, uniform(rng, -2.0, 2.0));
  p.b = normal_vector(rng, n) * std::pow(10.0, uniform(rng, -2.0, 1.0));
  switch (kind) {
    case Kind::kTinyBInactive:
    case Kind::kTinyBActive:
    case Kind::kTinyBViolated:
      p.b = p.b.normalized() * std::pow(10.0, uniform(rng, -9.0, -4.5));  // b^T b <= 1e-9
      break;
    case Kind::kSmallS:
      p.b = p.b.normalized() * std::sqrt(std::pow(10.0, uniform(rng, -7.8, -7.0)));
      break;
    case Kind::kParallelPlus:
      p.g = std::pow(10.0, uniform(rng, -1.0, 1.0)) * p.b;
      break;
    case Kind::kParallelMinus:
      p.g = -std::pow(10.0, uniform(rng, -1.0, 1.0)) * p.b;
      break;
    case Kind::kGZero:
      p.g.setZero();
      break;
    case Kind::kROrthogonal:
      p.g -= (p.g.dot(p.H_inv * p.b) / p.b.dot(p.H_inv * p.b)) * p.b;
      break;
    case Kind::kBZeroFeasible:
    case Kind::kBZeroViolated:
      p.b.setZero();
      break;
    default:
      break;
  }
  const double S = std::sqrt(2.0 * p.delta * p.b.dot(p.H_inv * p.b));
  switch (kind) {
    case Kind::kCut:
      p.range = 2;
      break;
    case Kind::kFar:
      p.range = 3;
      break;
    case Kind::kReach:
      p.range = 1;
      break;
    case Kind::kTooFar:
      p.range = 0;
      break;
    case Kind::kSmallS:
    case Kind::kROrthogonal:
    case Kind::kParallelPlus:
    case Kind::kParallelMinus:
    case Kind::kGZero:
      p.range = pick(rng, 4);
      break;
    default:
      break;
  }
  if (p.range >= 0) {
    p.c = c_in_range(rng, p.range, S);
  } else if (kind == Kind::kTinyBInactive) {
    p.c = c_in_range(rng, 3, S);
  } else if (kind == Kind::kTinyBActive) {
    const int which = pick(rng, 3);
    p.c = which == 0 ? 0.0 : which == 1 ? -uniform(rng, 0.5, 2.0) * 1e-12 : c_in_range(rng, 2, S);
  } else if (kind == Kind::kTinyBViolated) {
    const int which = pick(rng, 3);
    p.c = which == 0 ? 1e-12 : which == 1 ? uniform(rng, 0.02, 10.0) * S : uniform(rng, 0.01, 1.0);
  } else if (kind == Kind::kBZeroFeasible) {
    p.c = pick(rng, 2) == 0 ? 0.0 : -std::pow(10.0, uniform(rng, -12.0, 1.0));
  } else if (kind == Kind::kBZeroViolated) {
    p.c = std::pow(10.0, uniform(rng, -12.0, 1.0));
  } else if (kind == Kind::kCZero) {
    p.c = 0.0;
  } else if (kind == Kind::kCTinyNegative || kind == Kind::kCTinyPositive) {
    p.c = (kind == Kind::kCTinyNegative ? -1.0 : 1.0) * uniform(rng, 0.5, 2.0) * 1e-12;
  } else {  // the boundary kinds: c^2 / s = 2 delta with s exactly as the solver computes it
    const Eigen::LLT<MatrixXd> llt(p.H);
    const double s = p.b.dot(llt.solve(p.b));
    p.c = (kind == Kind::kBoundaryPlus ? 1.0 : -1.0) * std::sqrt(2.0 * p.delta * s);
  }
  return p;
}

// The cases a generated problem may legitimately produce.
bool case_allowed(const Generated& p, CpoCase got) {
  const auto by_range = [&](int range) { return static_cast<int>(got) == range; };
  switch (p.kind) {
    case Kind::kCut:
    case Kind::kFar:
    case Kind::kReach:
    case Kind::kTooFar:
    case Kind::kSmallS:
    case Kind::kROrthogonal:
    case Kind::kParallelPlus:
    case Kind::kParallelMinus:
      return by_range(p.range);
    case Kind::kTinyBInactive:
      return got == CpoCase::kWhollyFeasible;
    case Kind::kTinyBActive:
      return got == (p.c == 0.0 ? CpoCase::kInfeasibleDual : CpoCase::kPartlyFeasible);
    case Kind::kTinyBViolated:
      return got == CpoCase::kInfeasibleDual || got == CpoCase::kRecovery;
    case Kind::kBZeroFeasible:
      return got == CpoCase::kNoConstraint;
    case Kind::kBZeroViolated:
      return got == CpoCase::kNoStep;
    case Kind::kCZero:
    case Kind::kCTinyPositive:
      return got == CpoCase::kInfeasibleDual;
    case Kind::kCTinyNegative:
      return got == CpoCase::kPartlyFeasible;
    case Kind::kGZero:
      return p.range >= 2 ? got == CpoCase::kNoStep : by_range(p.range);
    case Kind::kBoundaryPlus:
      return got == CpoCase::kRecovery || got == CpoCase::kInfeasibleDual;
    case Kind::kBoundaryMinus:
      return got == CpoCase::kPartlyFeasible || got == CpoCase::kWhollyFeasible;
    case Kind::kCount:
      break;
  }
  return false;
}

// ---------------------------------------------------------------------------------------------------
// References, none of which uses the case analysis.

struct Reference {
  bool feasible = false;     // some point of the trust region satisfies the constraint
  double objective = -kInf;  // max of g^T x over the feasible set
  VectorXd x;                // a maximizer
  bool x_unique = false;     // the maximizer is unique and well determined: compare x itself
  double min_risk = kInf;    // min of b^T x over the trust region
  VectorXd x_min_risk;       // its minimizer
};

double h_norm(const MatrixXd& H, const VectorXd& v) {
  return std::sqrt(std::max(0.0, v.dot(H * v)));
}

constexpr int kCircleSamples = 200000;

struct CircleTable {
  std::vector<double> cos, sin;
};

const CircleTable& circle_table() {
  static const CircleTable table = [] {
    CircleTable t;
    t.cos.resize(kCircleSamples);
    t.sin.resize(kCircleSamples);
    for (int k = 0; k < kCircleSamples; ++k) {
      const double angle = kTwoPi * k / kCircleSamples;
      t.cos[static_cast<std::size_t>(k)] = std::cos(angle);
      t.sin[static_cast<std::size_t>(k)] = std::sin(angle);
    }
    return t;
  }();
  return table;
}

// The maximizer of a unimodal f on [lo, hi] (golden-section search).
template <typename F>
double golden_max(const F& f, double lo, double hi) {
  const double inv_phi = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - inv_phi * (hi - lo), x2 = lo + inv_phi * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < 200 && hi - lo > 1e-16 * (1.0 + std::abs(lo)); ++i) {
    if (f1 < f2) {
      lo = x1, x1 = x2, f1 = f2;
      x2 = lo + inv_phi * (hi - lo), f2 = f(x2);
    } else {
      hi = x2, x2 = x1, f2 = f1;
      x1 = hi - inv_phi * (hi - lo), f1 = f(x1);
    }
  }
  return 0.5 * (lo + hi);
}

// Between a feasible angle and an infeasible one, the feasible end of the feasible arc (bisection).
template <typename F>
double arc_end(const F& risk, double feasible, double infeasible) {
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (feasible + infeasible);
    (risk(mid) <= 0.0 ? feasible : infeasible) = mid;
  }
  return feasible;
}

// n = 2: with H = L L^T and y = L^T x the trust region is the disc |y|^2 <= 2 delta and the constraint the
// half-plane c + (L^-1 b)^T y <= 0. A linear objective's maximum over disc and half-plane lies on the arc
// of the circle inside the half-plane or at the chord's ends: sample the circle densely, add the exact
// circle-line intersections, refine the best sample by golden section inside its feasible arc.
Reference brute_force_2d(const MatrixXd& H, const VectorXd& g, const VectorXd& b, double c, double delta) {
  const Eigen::Matrix2d L = Eigen::LLT<MatrixXd>(H).matrixL();
  const Eigen::Vector2d gt = L.triangularView<Eigen::Lower>().solve(g);
  const Eigen::Vector2d bt = L.triangularView<Eigen::Lower>().solve(b);
  const double R = std::sqrt(2.0 * delta);
  const auto y_at = [&](double angle) { return Eigen::Vector2d(R * std::cos(angle), R * std::sin(angle)); };
  const auto objective = [&](double angle) { return gt.dot(y_at(angle)); };
  const auto risk = [&](double angle) { return c + bt.dot(y_at(angle)); };
  const auto to_x = [&](const Eigen::Vector2d& y) {
    const Eigen::Vector2d x = L.transpose().triangularView<Eigen::Upper>().solve(y);
    VectorXd out(2);  // element-wise: a vectorized copy into VectorXd trips GCC 12's -Warray-bounds
    out << x(0), x(1);
    return out;
  };
  const double tol = 1e-14 * (std::abs(c) + R * bt.norm());  // a sample on the line counts as feasible
  const double step = kTwoPi / kCircleSamples;

  const CircleTable& table = circle_table();
  const double g0 = R * gt(0), g1 = R * gt(1), b0 = R * bt(0), b1 = R * bt(1);
  int best = -1, lowest = 0;
  double best_f = -kInf, lowest_h = kInf;
  for (int k = 0; k < kCircleSamples; ++k) {
    const double co = table.cos[static_cast<std::size_t>(k)], si = table.sin[static_cast<std::size_t>(k)];
    const double h = b0 * co + b1 * si;
    if (h < lowest_h) lowest_h = h, lowest = k;
    if (c + h <= tol) {
      const double f = g0 * co + g1 * si;
      if (f > best_f) best_f = f, best = k;
    }
  }
  Reference ref;
  Eigen::Vector2d y_best = Eigen::Vector2d::Zero();
  if (best >= 0) {
    ref.feasible = true;
    const double angle = step * best;
    double lo = angle - step, hi = angle + step;
    if (risk(lo) > 0.0) lo = arc_end(risk, angle, lo);
    if (risk(hi) > 0.0) hi = arc_end(risk, angle, hi);
    const double refined = golden_max(objective, lo, hi);
    y_best = y_at(angle);
    best_f = gt.dot(y_best);
    if (risk(refined) <= tol && objective(refined) > best_f)
      y_best = y_at(refined), best_f = objective(refined);
  }
  const double bt2 = bt.squaredNorm();
  if (bt2 > 0.0) {
    const double half_sq = R * R - c * c / bt2;
    if (half_sq >= -1e-12 * R * R) {
      ref.feasible = true;
      const Eigen::Vector2d foot = (-c / bt2) * bt, along = Eigen::Vector2d(-bt(1), bt(0)) / std::sqrt(bt2);
      for (const double side : {-1.0, 1.0}) {
        const Eigen::Vector2d y = foot + side * std::sqrt(std::max(half_sq, 0.0)) * along;
        if (gt.dot(y) > best_f) best_f = gt.dot(y), y_best = y;
      }
    }
  }
  if (ref.feasible) {
    ref.objective = best_f;
    ref.x = to_x(y_best);
    // Unique unless g = 0 or g is parallel to b (then a whole chord or arc can be optimal).
    const double gn = gt.norm(), bn = bt.norm();
    ref.x_unique = gn > 0.0 && bn > 0.0 && std::abs(gt(0) * bt(1) - gt(1) * bt(0)) > 1e-3 * gn * bn;
  }
  const double low = golden_max([&](double angle) { return -bt.dot(y_at(angle)); }, step * (lowest - 1),
                                step * (lowest + 1));
  ref.min_risk = std::min(lowest_h, bt.dot(y_at(low)));
  ref.x_min_risk = to_x(lowest_h < bt.dot(y_at(low)) ? y_at(step * lowest) : y_at(low));
  return ref;
}

// n >= 3, g not parallel to b and g != 0: the maximizer is x(nu) = sqrt(2 delta) H^-1 v / |v|_{H^-1},
// v = g - nu b, for the smallest nu >= 0 that makes it feasible (b^T x(nu) decreases in nu). H^-1 is the
// one built with H, not a factorization of H.
Reference bisection_reference(const MatrixXd& H_inv, const VectorXd& g, const VectorXd& b, double c,
                              double delta) {
  const double R = std::sqrt(2.0 * delta);
  const auto x_of = [&](double nu) -> VectorXd {
    const VectorXd v = g - nu * b, w = H_inv * v;
    return (R / std::sqrt(v.dot(w))) * w;
  };
  const auto risk = [&](double nu) { return c + b.dot(x_of(nu)); };
  Reference ref;
  const VectorXd p = H_inv * b;
  ref.x_min_risk = (-R / std::sqrt(b.dot(p))) * p;
  ref.min_risk = b.dot(ref.x_min_risk);
  if (c + ref.min_risk > 0.0) return ref;  // not even the lowest-risk point is feasible
  ref.feasible = true;
  ref.x_unique = true;
  if (risk(0.0) <= 0.0) {
    ref.x = x_of(0.0);
  } else {
    double lo = 0.0, hi = 1.0;
    while (risk(hi) > 0.0 && hi < 1e300) lo = hi, hi *= 2.0;
    for (int i = 0; i < 2000; ++i) {
      const double mid = 0.5 * (lo + hi);
      if (!(mid > lo && mid < hi)) break;
      (risk(mid) > 0.0 ? lo : hi) = mid;
    }
    ref.x = x_of(hi);
  }
  ref.objective = g.dot(ref.x);
  return ref;
}

// b = 0: feasible iff c <= 0, and then the trust-region step sqrt(2 delta / q) H^-1 g.
Reference zero_b_reference(const MatrixXd& H_inv, const VectorXd& g, double c, double delta) {
  Reference ref;
  ref.x_min_risk = VectorXd::Zero(g.size());
  ref.min_risk = 0.0;
  if (c > 0.0) return ref;
  ref.feasible = true;
  ref.x_unique = true;
  const VectorXd x_g = H_inv * g;
  ref.x = std::sqrt(2.0 * delta / g.dot(x_g)) * x_g;
  ref.objective = g.dot(ref.x);
  return ref;
}

// g = k b (k = 0 included): with t = b^T x in [-S, S], S = sqrt(2 delta s), the problem is maximize k t
// subject to t <= -c, and x = (t / s) H^-1 b reaches every such t.
Reference parallel_reference(const MatrixXd& H_inv, const VectorXd& b, double k, double c, double delta) {
  Reference ref;
  const VectorXd p = H_inv * b;
  const double s = b.dot(p), S = std::sqrt(2.0 * delta * s);
  ref.x_min_risk = (-S / s) * p;
  ref.min_risk = -S;
  if (c - S > 0.0) return ref;
  ref.feasible = true;
  const double t = k > 0.0 ? std::min(S, -c) : -S;
  ref.x = (t / s) * p;
  ref.objective = k * t;
  ref.x_unique = k < 0.0 || (k > 0.0 && -c > S);
  return ref;
}

// The loss-form dual of the paper's appendix (as a widely used implementation codes it), fed the ASCENT
// gradient's r: nu = max(0, lambda c - r) / s, regions split at r / c, the dual maximized. The sign trap.
struct Coefficients {
  double coef_g = 0.0, coef_b = 0.0;
};

Coefficients loss_form_step(double q, double r, double s, double c, double delta) {
  const double A = q - r * r / s, B = 2.0 * delta - c * c / s;
  const double lam_mid = r / c, L_mid = -0.5 * (q / lam_mid + lam_mid * 2.0 * delta);
  double lam_a = std::sqrt(A / B), L_a = -std::sqrt(A * B) - r * c / s;
  double lam_b = std::sqrt(q / (2.0 * delta)), L_b = -std::sqrt(2.0 * q * delta);
  double lam = 0.0;
  if (lam_mid > 0.0) {
    if (c < 0.0) {
      if (lam_a > lam_mid) lam_a = lam_mid, L_a = L_mid;
      if (lam_b < lam_mid) lam_b = lam_mid, L_b = L_mid;
    } else {
      if (lam_a < lam_mid) lam_a = lam_mid, L_a = L_mid;
      if (lam_b > lam_mid) lam_b = lam_mid, L_b = L_mid;
    }
    lam = L_a >= L_b ? lam_a : lam_b;
  } else {
    lam = c < 0.0 ? lam_b : lam_a;
  }
  const double nu = std::max(0.0, lam * c - r) / s;
  return {1.0 / lam, -nu / lam};
}

// ---------------------------------------------------------------------------------------------------
// Checks of one problem against its reference.

struct Stats {
  std::array<int, 7> per_case{};
  std::array<int, kKindCount> per_kind{};
  int dual_r_negative = 0, dual_r_positive = 0, dual_r_near_zero = 0;  // cases 1 and 2 by r's sign
  int x_compared = 0, kkt_checked = 0, ill_conditioned = 0, cancellation_widened = 0;
  double worst_objective = 0.0, worst_x = 0.0, worst_risk = 0.0, worst_region = 0.0, worst_kkt = 0.0;
  double worst_cancellation = 0.0;  // the largest 16 eps q / A added to a tolerance
};

void check_problem(const Generated& p, const Reference& ref, double objective_tol, const std::string& where,
                   Stats& stats) {
  LinearizedStep info;
  const VectorXd x = solve_linearized_step(p.H, p.g, p.b, p.c, p.delta, &info);
  ++stats.per_case[static_cast<std::size_t>(info.cpo_case)];
  ++stats.per_kind[static_cast<std::size_t>(p.kind)];
  if (p.cond >= 1e5) ++stats.ill_conditioned;
  const std::string label = where + " kind " + kind_name(p.kind) + " range " + std::to_string(p.range) +
                            " case " + cpo_case_name(info.cpo_case) + " cond " + std::to_string(p.cond);
  ASSERT_TRUE(case_allowed(p, info.cpo_case)) << label;
  ASSERT_TRUE(x.allFinite()) << label;

  const double R = std::sqrt(2.0 * p.delta);
  const double q = p.g.dot(p.H_inv * p.g), s = p.b.dot(p.H_inv * p.b), S = R * std::sqrt(s);
  const double f_scale = R * std::sqrt(q);  // |g^T x| <= f_scale on the trust region
  const double risk_scale = std::max(std::abs(p.c) + S, 1e-300);  // b = 0 with c = 0: no scale at all
  const double gain = p.g.dot(x), change = p.b.dot(x), region = 0.5 * x.dot(p.H * x);
  EXPECT_NEAR(info.predicted_gain, gain, 1e-9 * f_scale + 1e-300) << label;
  EXPECT_NEAR(info.predicted_risk_change, change, 1e-9 * S + 1e-300) << label;
  EXPECT_GE(info.nu, 0.0) << label;
  EXPECT_GE(info.lambda, 0.0) << label;

  if (info.cpo_case == CpoCase::kNoStep) {
    EXPECT_FALSE(info.moves()) << label;
    EXPECT_TRUE(x.isZero(0.0)) << label;
    EXPECT_STRNE(info.reason, "") << label;
    if (p.kind == Kind::kGZero) {
      EXPECT_TRUE(ref.feasible) << label;
    }
    return;
  }
  EXPECT_STREQ(info.reason, "") << label;

  const auto note_region = [&](double err) { stats.worst_region = std::max(stats.worst_region, err); };
  if (info.cpo_case == CpoCase::kRecovery || p.kind == Kind::kBoundaryPlus) {
    // The point of the trust region with the lowest risk (in the boundary case the only feasible point,
    // which is the same point).
    if (info.cpo_case == CpoCase::kRecovery && p.kind != Kind::kBoundaryPlus) {
      EXPECT_FALSE(ref.feasible) << label;
    }
    const double err = h_norm(p.H, x - ref.x_min_risk) / R;
    stats.worst_x = std::max(stats.worst_x, err);
    EXPECT_LE(err, kStepTol) << label;
    EXPECT_NEAR(change, ref.min_risk, 1e-9 * S) << label;
    EXPECT_NEAR(region, p.delta, 1e-9 * p.delta) << label;
    note_region(std::abs(region - p.delta) / p.delta);
    if (p.kind == Kind::kBoundaryPlus) {
      EXPECT_LE(p.c + change, kFeasibleTol * risk_scale) << label;
    }
    return;
  }

  // A feasible problem: the step is feasible and optimal.
  ASSERT_TRUE(ref.feasible) << label;
  // g parallel to b, or g = 0: the optimum can be the constraint's foot point, reached with lambda = 0.
  const bool degenerate =
      p.kind == Kind::kParallelPlus || p.kind == Kind::kParallelMinus || p.kind == Kind::kGZero;
  // Cases 1 and 2 scale the step by lambda = sqrt(A / B), A = q - r^2 / s: from the rounded q, r, s the
  // solver knows A only to +-eps q, so the step's scale carries a relative error ~ eps q / A, large where g
  // is nearly parallel to b in H^-1's metric (q / A up to 1e8 here: in 2-D an ill-conditioned H^-1 lines
  // every vector up with its dominant axis). That is the precision of the scalar interface, not a fault;
  // the tolerances of the scale-dependent checks add 16 eps q / A, A computed accurately from vectors.
  const bool dual_case =
      info.cpo_case == CpoCase::kInfeasibleDual || info.cpo_case == CpoCase::kPartlyFeasible;
  double cancellation = 0.0;
  if (dual_case && q > 0.0 && !degenerate) {  // degenerate: the solver zeroes A, no cancellation
    const VectorXd v = p.g - (p.g.dot(p.H_inv * p.b) / s) * p.b;  // the part of g H^-1-orthogonal to b
    cancellation =
        16.0 * std::numeric_limits<double>::epsilon() * q / std::max(v.dot(p.H_inv * v), 1e-300 * q);
    if (cancellation > kFeasibleTol) ++stats.cancellation_widened;
    stats.worst_cancellation = std::max(stats.worst_cancellation, cancellation);
  }
  const double risk_err = (p.c + change) / risk_scale, region_err = region / p.delta - 1.0;
  stats.worst_risk = std::max(stats.worst_risk, risk_err);
  note_region(region_err);
  EXPECT_LE(risk_err, kFeasibleTol) << label;
  EXPECT_LE(region_err, kFeasibleTol + cancellation) << label;
  const double objective_err = std::abs(gain - ref.objective) / std::max(f_scale, 1e-300);
  stats.worst_objective = std::max(stats.worst_objective, q > 0.0 ? objective_err : 0.0);
  EXPECT_LE(std::abs(gain - ref.objective), (objective_tol + cancellation) * f_scale) << label;
  if (ref.x_unique) {
    const double err = h_norm(p.H, x - ref.x) / R;
    stats.worst_x = std::max(stats.worst_x, err);
    ++stats.x_compared;
    EXPECT_LE(err, kStepTol + cancellation) << label;
  }

  // The multipliers and the KKT conditions of max g^T x - nu (c + b^T x) - lambda (1/2 x^T H x - delta).
  if (dual_case) {
    const double r = p.g.dot(p.H_inv * p.b);
    if (p.kind == Kind::kROrthogonal) {
      ++stats.dual_r_near_zero;
    } else if (!degenerate) {
      ++(r < 0.0 ? stats.dual_r_negative : stats.dual_r_positive);
    }
    // lambda = 0 only in the limit of g parallel to b (x_g = (r / s) p, the constraint's foot point).
    if (!degenerate) {
      EXPECT_GT(info.lambda, 0.0) << label;
    }
  } else {
    EXPECT_EQ(info.nu, 0.0) << label;
    EXPECT_GT(info.lambda, 0.0) << label;
  }
  if (std::isfinite(info.lambda) && std::isfinite(info.nu) && q > 0.0) {
    ++stats.kkt_checked;
    const VectorXd hx = p.H * x;
    const VectorXd w = p.g - info.nu * p.b - info.lambda * hx;
    const double stationarity = w.norm() / (p.g.norm() + info.nu * p.b.norm() + info.lambda * hx.norm());
    const double slack_nu = info.nu * std::abs(p.c + change) / (std::max(info.nu, 1e-300) * risk_scale);
    const double slack_lambda = info.lambda > 0.0 ? std::abs(region - p.delta) / p.delta : 0.0;
    stats.worst_kkt = std::max({stats.worst_kkt, stationarity, info.nu > 0.0 ? slack_nu : 0.0, slack_lambda});
    EXPECT_LE(stationarity, kKktTol) << label;
    if (info.nu > 0.0) {
      EXPECT_LE(slack_nu, kKktTol) << label;
    }
    EXPECT_LE(slack_lambda, kKktTol + cancellation) << label;
  }
}

void print_stats(const char* name, const Stats& st, double seconds) {
  std::printf(
      "[ %s ] per case (recovery, infeasible_dual, partly, wholly, no_constraint, no_step, invalid): "
      "%d %d %d %d %d %d %d; cases 1-2 with r<0 %d, r>0 %d, r~0 %d; x compared %d, KKT %d, cond>=1e5 %d; "
      "tolerance widened for eps q / A %d (at most %.1e); worst: objective %.2e, x %.2e, risk %.2e, region "
      "%.2e, KKT %.2e; %.3f s\n",
      name, st.per_case[0], st.per_case[1], st.per_case[2], st.per_case[3], st.per_case[4], st.per_case[5],
      st.per_case[6], st.dual_r_negative, st.dual_r_positive, st.dual_r_near_zero, st.x_compared,
      st.kkt_checked, st.ill_conditioned, st.cancellation_widened, st.worst_cancellation, st.worst_objective,
      st.worst_x, st.worst_risk, st.worst_region, st.worst_kkt, seconds);
}

// Every case is hit often enough that a wrong branch could not hide.
void expect_coverage(const Stats& st, int per_case_minimum) {
  for (int k = 0; k <= static_cast<int>(CpoCase::kNoStep); ++k) {
    EXPECT_GE(st.per_case[static_cast<std::size_t>(k)], per_case_minimum)
        << cpo_case_name(static_cast<CpoCase>(k));
  }
  EXPECT_EQ(st.per_case[static_cast<std::size_t>(CpoCase::kInvalid)], 0);
  EXPECT_GE(st.dual_r_negative, 50);
  EXPECT_GE(st.dual_r_positive, 50);
  EXPECT_GE(st.dual_r_near_zero, 30);
  EXPECT_GE(st.ill_conditioned, 300);
  EXPECT_LE(st.worst_cancellation, 1e-4);  // the widening for eps q / A stays 10x below a modelling error
}

// ---------------------------------------------------------------------------------------------------
// The tests.

// The worked example of docs/paper.md ("CPO as the reference implementations compute it"): case 2, the known multipliers and the step on both boundaries.
TEST(CpoStep, WorkedExampleOfTheReferenceNotes) {
  const MatrixXd H = MatrixXd::Identity(2, 2);
  const VectorXd g = Eigen::Vector2d(1.0, 1.0), b = Eigen::Vector2d(1.0, 0.0);
  LinearizedStep info;
  const VectorXd x = solve_linearized_step(H, g, b, -0.5, 0.5, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_NEAR(info.lambda, std::sqrt(4.0 / 3.0), 1e-12);
  EXPECT_NEAR(info.nu, 1.0 - std::sqrt(1.0 / 3.0), 1e-12);
  ASSERT_EQ(x.size(), 2);
  EXPECT_NEAR(x(0), 0.5, 1e-12);
  EXPECT_NEAR(x(1), std::sqrt(0.75), 1e-12);
  EXPECT_NEAR(x.norm(), 1.0, 1e-12);
  EXPECT_NEAR(info.predicted_gain, 0.5 + std::sqrt(0.75), 1e-12);
  EXPECT_NEAR(info.predicted_risk_change, 0.5, 1e-12);

  // The scalar overload gives the same coefficients: x = coef_g g + coef_b b here (H = I).
  LinearizedProblem problem;
  problem.q = 2.0, problem.r = 1.0, problem.s = 1.0, problem.c = -0.5, problem.delta = 0.5;
  problem.b_norm_sq = 1.0;
  const LinearizedStep step = solve_linearized_step(problem);
  EXPECT_EQ(step.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_NEAR(step.coef_g, std::sqrt(0.75), 1e-12);
  EXPECT_NEAR(step.coef_b, 0.5 - std::sqrt(0.75), 1e-12);

  const Reference ref = brute_force_2d(H, g, b, -0.5, 0.5);
  ASSERT_TRUE(ref.feasible);
  EXPECT_NEAR(ref.objective, 0.5 + std::sqrt(0.75), 1e-12);
  EXPECT_LE((ref.x - x).norm(), 1e-9);
}

// The two references agree with each other (and with closed forms) where they overlap, so neither can be
// wrong in a way that happens to match the solver.
TEST(CpoStep, ReferencesAgreeWithEachOtherAndWithClosedForms) {
  std::mt19937_64 rng(7);
  int feasible = 0, infeasible = 0;
  for (int i = 0; i < 200; ++i) {
    MatrixXd H, H_inv;
    random_spd(rng, 2, std::pow(10.0, uniform(rng, 0.0, 4.0)), H, H_inv);
    const VectorXd g = normal_vector(rng, 2), b = normal_vector(rng, 2);
    const double delta = uniform(rng, 0.01, 1.0), S = std::sqrt(2.0 * delta * b.dot(H_inv * b));
    const double c = uniform(rng, -2.0, 2.0) * S;
    const Reference brute = brute_force_2d(H, g, b, c, delta),
                    nu = bisection_reference(H_inv, g, b, c, delta);
    ASSERT_EQ(brute.feasible, nu.feasible) << i;
    EXPECT_NEAR(brute.min_risk, -S, 1e-9 * S) << i;
    EXPECT_LE(h_norm(H, brute.x_min_risk - nu.x_min_risk), 1e-6 * std::sqrt(2.0 * delta)) << i;
    if (!brute.feasible) {
      ++infeasible;
      continue;
    }
    ++feasible;
    const double f_scale = std::sqrt(2.0 * delta * g.dot(H_inv * g));
    EXPECT_NEAR(brute.objective, nu.objective, 1e-9 * f_scale) << i;
    EXPECT_LE(h_norm(H, brute.x - nu.x), 1e-6 * std::sqrt(2.0 * delta)) << i;
    // Where the constraint is inactive both find the trust-region step sqrt(2 delta / q) H^-1 g.
    const VectorXd x_tr = std::sqrt(2.0 * delta / g.dot(H_inv * g)) * (H_inv * g);
    if (c + b.dot(x_tr) < 0.0) {
      EXPECT_NEAR(brute.objective, g.dot(x_tr), 1e-12 * f_scale) << i;
    }
  }
  EXPECT_GE(feasible, 100);
  EXPECT_GE(infeasible, 30);
}

// Thousands of random n = 2 problems over every case and degenerate corner, against the brute force.
TEST(CpoStep, RandomProblemsMatchBruteForceOnTheCircle) {
  const auto start = std::chrono::steady_clock::now();
  std::mt19937_64 rng(20240601);
  Stats stats;
  for (int i = 0; i < 100 * kKindCount; ++i) {
    const Generated p = generate(rng, 2, static_cast<Kind>(i % kKindCount));
    const Reference ref = brute_force_2d(p.H, p.g, p.b, p.c, p.delta);
    check_problem(p, ref, kObjectiveTol2d, "n=2 #" + std::to_string(i), stats);
    if (::testing::Test::HasFatalFailure()) return;
  }
  print_stats("n=2 brute force", stats,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  expect_coverage(stats, 100);
  for (int k = 0; k < kKindCount; ++k) EXPECT_EQ(stats.per_kind[static_cast<std::size_t>(k)], 100);
}

// The same over n = 3..6 against the bisection on nu (or the closed form where g is parallel to b).
TEST(CpoStep, RandomProblemsMatchBisectionOnTheMultiplier) {
  const auto start = std::chrono::steady_clock::now();
  std::mt19937_64 rng(99);
  Stats stats;
  for (int i = 0; i < 120 * kKindCount; ++i) {
    const Eigen::Index n = 3 + (i / kKindCount) % 4;
    const Generated p = generate(rng, n, static_cast<Kind>(i % kKindCount));
    Reference ref;
    if (p.kind == Kind::kBZeroFeasible || p.kind == Kind::kBZeroViolated) {
      ref = zero_b_reference(p.H_inv, p.g, p.c, p.delta);
    } else if (p.kind == Kind::kParallelPlus || p.kind == Kind::kParallelMinus || p.kind == Kind::kGZero) {
      const double k = p.kind == Kind::kGZero ? 0.0 : p.g.dot(p.b) / p.b.squaredNorm();
      ref = parallel_reference(p.H_inv, p.b, k, p.c, p.delta);
    } else {
      ref = bisection_reference(p.H_inv, p.g, p.b, p.c, p.delta);
    }
    check_problem(p, ref, kObjectiveTolNu, "n=" + std::to_string(n) + " #" + std::to_string(i), stats);
    if (::testing::Test::HasFatalFailure()) return;
  }
  print_stats("n=3..6 bisection", stats,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  expect_coverage(stats, 100);
}

// The scalar solver's corners in exactly representable numbers: c^2 / s = 2 delta with c > 0 (the one
// feasible point -(c / s) p) and c < 0 (the plane touches the region), c = 0 with r > 0 and r < 0, g = 0,
// a negligible b with c ~ +-1e-12, and s = 0.
TEST(CpoStep, ExactBoundaryAndZeroCornersOfTheScalarSolver) {
  LinearizedProblem p;
  p.q = 2.0, p.r = 1.0, p.s = 1.0, p.delta = 0.5, p.b_norm_sq = 1.0;
  p.c = 1.0;  // c^2 / s = 1 = 2 delta
  LinearizedStep step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_EQ(step.coef_g, 0.0);
  EXPECT_EQ(step.coef_b, -1.0);
  EXPECT_EQ(step.predicted_risk_change, -1.0);  // c + b^T x = 0: the one feasible point
  p.c = std::nextafter(1.0, 2.0);               // just beyond: infeasible, the recovery step
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kRecovery);
  EXPECT_EQ(step.coef_b, -1.0);
  p.c = -1.0;  // the plane touches the trust region: the trust-region step, risk change r sqrt(2 delta / q)
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_NEAR(step.coef_g, 1.0 / std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(step.coef_b, 0.0, 1e-15);
  EXPECT_LE(p.c + step.predicted_risk_change, 0.0);
  // c = 0 with r > 0: the projection of H^-1 g onto b's null space, nu = r / s.
  p.c = 0.0;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_NEAR(step.nu, 1.0, 1e-15);
  EXPECT_NEAR(step.predicted_risk_change, 0.0, 1e-15);
  EXPECT_NEAR(step.predicted_gain, 1.0, 1e-15);  // sqrt(2 delta A), A = 1
  // c = 0 with r < 0: the trust-region step is feasible.
  p.r = -1.0;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_EQ(step.nu, 0.0);
  EXPECT_NEAR(step.predicted_gain, std::sqrt(2.0), 1e-15);
  // g = 0 (q = r = 0): nothing to gain where feasible, the foot point where the risk must fall.
  p.q = 0.0, p.r = 0.0, p.c = -0.5;
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kNoStep);
  p.c = 0.5;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_NEAR(p.c + step.predicted_risk_change, 0.0, 1e-15);
  // A tiny b (b^T b = 1e-9, s = 1e-9: the trust region reaches a risk change of sqrt(2 delta s) ~ 3e-5)
  // with c = -1e-12: the constraint is kept (case 2), and the step respects it.
  p.q = 2.0, p.r = 1e-9, p.s = 1e-9, p.b_norm_sq = 1e-9, p.c = -1e-12;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_LE(p.c + step.predicted_risk_change, 1e-15 * std::sqrt(p.s));
  // ... and with c = 1e-12 > 0, reachable: case 1, feasible again after the step.
  p.c = 1e-12;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kInfeasibleDual);
  EXPECT_LE(p.c + step.predicted_risk_change, 1e-15 * std::sqrt(p.s));
  // c far beyond the reach: the recovery step, of the full trust region.
  p.c = 1.0;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kRecovery);
  EXPECT_NEAR(step.predicted_risk_change, -std::sqrt(2.0 * p.delta * p.s), 1e-20);
  // s = 0 (whatever b^T b): no direction moves the risk; the trust-region step where c <= 0, no step
  // where c > 0 (no division by s). A subnormal s is 0 for the guard.
  p.s = 0.0, p.b_norm_sq = 1.0, p.r = 0.0, p.c = 0.25;
  step = solve_linearized_step(p);
  EXPECT_EQ(step.cpo_case, CpoCase::kNoStep);
  EXPECT_TRUE(std::isfinite(step.predicted_gain));
  p.c = -0.25;
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kNoConstraint);
  p.s = std::numeric_limits<double>::denorm_min(), p.c = 0.25;
  EXPECT_EQ(solve_linearized_step(p).cpo_case, CpoCase::kNoStep);
}

// A tiny b with a badly conditioned H: b^T b = 1e-10, far below the reference implementations' 1e-8,
// while s = b^T H^-1 b = 1e-4 lets the trust region move the risk by sqrt(2 delta s) ~ 1.4e-3, more than
// the slack -c = 5e-4. Dropping the constraint there (their case 4) breaks it by about 5e-4; the step
// keeps it and matches a brute-force search of the feasible part of the trust region's boundary.
TEST(CpoStep, TinyBWithABadlyConditionedHKeepsTheConstraint) {
  const double angle = 0.3;
  Eigen::Matrix2d rotation;
  rotation << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
  const Eigen::Matrix2d H = rotation * Eigen::Vector2d(1.0, 1e-6).asDiagonal() * rotation.transpose();
  const Eigen::Vector2d b = rotation * Eigen::Vector2d(0.0, 1e-5), g = rotation * Eigen::Vector2d(1.0, 1e-3);
  const double c = -5e-4, delta = 0.01;
  ASSERT_LT(b.squaredNorm(), 1e-8);
  LinearizedStep info;
  const VectorXd x = solve_linearized_step(MatrixXd(H), VectorXd(g), VectorXd(b), c, delta, &info);
  EXPECT_EQ(info.cpo_case, CpoCase::kPartlyFeasible);
  EXPECT_LE(c + b.dot(x), 1e-12);
  EXPECT_LE(0.5 * x.dot(H * x), delta * (1.0 + 1e-9));
  // The case-4 step the references take: the trust region's boundary along H^-1 g, infeasible.
  const Eigen::Vector2d x_g = H.llt().solve(g);
  const Eigen::Vector2d x4 = std::sqrt(2.0 * delta / g.dot(x_g)) * x_g;
  EXPECT_GT(c + b.dot(x4), 4e-4);
  // Brute force: the best feasible point on the boundary 1/2 x^T H x = delta (with a linear objective
  // the optimum lies there, at an end of the constraint's chord or where the boundary is tangent).
  const Eigen::LLT<Eigen::Matrix2d> llt(H);
  double best = -1e300;
  const int n = 2000000;
  for (int k = 0; k < n; ++k) {
    const double t = 2.0 * M_PI * k / n;
    const Eigen::Vector2d y = std::sqrt(2.0 * delta) * llt.matrixU().solve(Eigen::Vector2d(std::cos(t), std::sin(t)));
    if (c + b.dot(y) <= 0.0) best = std::max(best, g.dot(y));
  }
  EXPECT_NEAR(g.dot(x), best, 1e-6 * std::sqrt(2.0 * delta * g.dot(x_g)));
  EXPECT_GE(g.dot(x), best - 1e-9);
}

// The feasibility rule of docs/paper.md, erratum 1, in exactly representable numbers (no rounding at the
// boundary): infeasible iff c > 0 and c^2 / s > 2 delta, and the paper's rule (no factor 2) differs.
TEST(LinearizedFeasible, RuleOnAnExactGrid) {
  const double tiny = std::ldexp(1.0, -40);
  const double underflows = std::ldexp(1.0, -600);  // c * c underflows to 0
  const std::vector<double> cs = {-2.0, -1.0, -0.5, -tiny, -0.0, 0.0, underflows, tiny, 0.5, 1.0, 2.0};
  const std::vector<double> ss = {0.0, tiny * tiny, tiny, 0.25, 0.5, 1.0, 2.0, 4.0};
  const std::vector<double> deltas = {tiny / 2.0, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0, 2.0};
  int infeasible = 0, paper_differs = 0, on_boundary = 0;
  for (const double c : cs) {
    for (const double s : ss) {
      for (const double delta : deltas) {
        const bool expected = !(c > 0.0 && (s == 0.0 || c * c / s > 2.0 * delta));
        const bool paper = !(c > 0.0 && (s == 0.0 || c * c / s > delta));
        EXPECT_EQ(linearized_feasible(c, s, delta), expected) << c << " " << s << " " << delta;
        infeasible += expected ? 0 : 1;
        paper_differs += paper != expected ? 1 : 0;
        on_boundary += s > 0.0 && c > 0.0 && c * c / s == 2.0 * delta ? 1 : 0;
      }
    }
  }
  EXPECT_GE(infeasible, 50);
  EXPECT_GE(paper_differs, 10);
  EXPECT_GE(on_boundary, 3);
  // The named corners.
  EXPECT_TRUE(linearized_feasible(0.0, 0.0, 0.5));  // c = 0: the current point is feasible
  EXPECT_TRUE(linearized_feasible(0.0, 1.0, 0.5));
  EXPECT_TRUE(linearized_feasible(-1.0, 0.0, 0.5));     // c < 0, s = 0: feasible, nothing moves the risk
  EXPECT_FALSE(linearized_feasible(1e-300, 0.0, 0.5));  // c > 0, s = 0: nothing can reduce the risk (c^2 = 0)
  EXPECT_FALSE(linearized_feasible(1e-3, 0.0, 1e300));
  EXPECT_TRUE(linearized_feasible(1.0, 1.0, 0.5));  // c^2 / s = 2 delta exactly: one feasible point
  EXPECT_FALSE(linearized_feasible(std::nextafter(1.0, 2.0), 1.0, 0.5));
  // The paper's version (c^2 / s > delta) calls this infeasible; the trust region reaches c - sqrt(2 delta
  // s) = 1 - sqrt(1.5) < 0.
  EXPECT_TRUE(linearized_feasible(1.0, 1.0, 0.75));
  EXPECT_TRUE(linearized_feasible(-5.0, 1.0, 0.01));  // the paper's sentence inverted: c < 0 is feasible
}

// linearized_feasible agrees with the brute force (some point of the trust region satisfies the
// constraint) and with the solver (infeasible iff recovery) on random problems around the boundary.
TEST(LinearizedFeasible, AgreesWithBruteForceAndTheSolver) {
  std::mt19937_64 rng(3);
  int feasible = 0, infeasible = 0, near_boundary = 0;
  for (int i = 0; i < 300; ++i) {
    MatrixXd H, H_inv;
    random_spd(rng, 2, std::pow(10.0, uniform(rng, 0.0, 6.0)), H, H_inv);
    const VectorXd g = normal_vector(rng, 2), b = normal_vector(rng, 2) * std::pow(10.0, uniform(rng, -2, 1));
    const double delta = std::pow(10.0, uniform(rng, -3.0, 0.0));
    const double s = b.dot(Eigen::LLT<MatrixXd>(H).solve(b)), S = std::sqrt(2.0 * delta * s);
    // Half near the boundary (1e-3 relative, well above the rounding of s), half anywhere in [-3 S, 3 S].
    const double u =
        i % 2 == 0 ? uniform(rng, -3.0, 3.0) : (i % 4 == 1 ? 1.0 : -1.0) * uniform(rng, 1e-3, 1e-2);
    const double c = i % 2 == 0 ? u * S : (1.0 + u) * S;
    near_boundary += i % 2;
    const Reference ref = brute_force_2d(H, g, b, c, delta);
    const bool rule = linearized_feasible(c, s, delta);
    EXPECT_EQ(rule, ref.feasible) << i << " c/S = " << c / S;
    LinearizedStep info;
    solve_linearized_step(H, g, b, c, delta, &info);
    EXPECT_EQ(info.cpo_case == CpoCase::kRecovery, !rule) << i;
    ++(rule ? feasible : infeasible);
  }
  EXPECT_GE(feasible, 100);
  EXPECT_GE(infeasible, 100);
  EXPECT_EQ(near_boundary, 150);
}

// Non-finite or out-of-range scalars give kInvalid with a reason and no step, never a division by zero.
TEST(CpoStep, GuardsOfTheScalarSolver) {
  LinearizedProblem base;
  base.q = 2.0, base.r = 1.0, base.s = 1.0, base.c = -0.5, base.delta = 0.5, base.b_norm_sq = 1.0;
  ASSERT_EQ(solve_linearized_step(base).cpo_case, CpoCase::kPartlyFeasible);
  const auto expect_invalid = [](const LinearizedProblem& p, const std::string& what) {
    const LinearizedStep step = solve_linearized_step(p);
    EXPECT_EQ(step.cpo_case, CpoCase::kInvalid) << what;
    EXPECT_STRNE(step.reason, "") << what;
    EXPECT_FALSE(step.moves()) << what;
    EXPECT_EQ(step.lambda, 0.0) << what;
    EXPECT_EQ(step.nu, 0.0) << what;
    EXPECT_EQ(step.predicted_gain, 0.0) << what;
    EXPECT_EQ(step.predicted_risk_change, 0.0) << what;
  };
  const std::array<double LinearizedProblem::*, 6> fields = {
      &LinearizedProblem::q, &LinearizedProblem::r,     &LinearizedProblem::s,
      &LinearizedProblem::c, &LinearizedProblem::delta, &LinearizedProblem::b_norm_sq};
  const std::array<const char*, 6> names = {"q", "r", "s", "c", "delta", "b_norm_sq"};
  for (std::size_t f = 0; f < fields.size(); ++f) {
    for (const double bad : {kNaN, kInf, -kInf}) {
      LinearizedProblem p = base;
      p.*fields[f] = bad;
      expect_invalid(p, std::string(names[f]) + " = " + std::to_string(bad));
    }
  }
  for (const double delta : {0.0, -0.0, -1.0, -1e-300}) {
    LinearizedProblem p = base;
    p.delta = delta;
    expect_invalid(p, "delta = " + std::to_string(delta));
  }
  for (std::size_t f : {std::size_t{0}, std::size_t{2}, std::size_t{5}}) {  // q, s, b^T b < 0: H not PD
    LinearizedProblem p = base;
    p.*fields[f] = -1e-3;
    expect_invalid(p, std::string(names[f]) + " < 0");
  }
  LinearizedProblem tiny_delta = base;  // a tiny but positive delta is valid
  tiny_delta.delta = 1e-300;
  EXPECT_NE(solve_linearized_step(tiny_delta).cpo_case, CpoCase::kInvalid);
}

// The dense overload: a non-PD, non-square or mis-sized H, and non-finite g, b, H, c or delta, give
// kInvalid, a reason and a zero step of g's size (finite: never 0 * NaN).
TEST(CpoStep, GuardsOfTheDenseSolver) {
  const VectorXd g = Eigen::Vector2d(1.0, 1.0), b = Eigen::Vector2d(1.0, 0.0);
  const MatrixXd I = MatrixXd::Identity(2, 2);
  const auto expect_invalid = [](const MatrixXd& H, const VectorXd& gg, const VectorXd& bb, double c,
                                 double delta, const std::string& what) {
    LinearizedStep info;
    info.cpo_case = CpoCase::kPartlyFeasible;  // must be overwritten
    const VectorXd x = solve_linearized_step(H, gg, bb, c, delta, &info);
    EXPECT_EQ(info.cpo_case, CpoCase::kInvalid) << what;
    EXPECT_STRNE(info.reason, "") << what;
    EXPECT_FALSE(info.moves()) << what;
    EXPECT_EQ(x.size(), gg.size()) << what;
    EXPECT_TRUE(x.allFinite()) << what;
    EXPECT_TRUE(x.isZero(0.0)) << what;
  };
  MatrixXd indefinite(2, 2), negative(2, 2), singular(2, 2);
  indefinite << 1.0, 2.0, 2.0, 1.0;
  negative << 1.0, 0.0, 0.0, -1.0;
  singular << 1.0, 1.0, 1.0, 1.0;
  expect_invalid(indefinite, g, b, -0.5, 0.5, "indefinite H");
  expect_invalid(negative, g, b, -0.5, 0.5, "H with a negative eigenvalue");
  expect_invalid(MatrixXd::Zero(2, 2), g, b, -0.5, 0.5, "H = 0");
  expect_invalid(-I, g, b, -0.5, 0.5, "H = -I");
  expect_invalid(singular, g, b, -0.5, 0.5, "singular H");
  expect_invalid(MatrixXd::Identity(3, 2), Eigen::Vector3d(1.0, 1.0, 1.0), Eigen::Vector3d(1.0, 0.0, 0.0),
                 -0.5, 0.5, "3x2 H");
  expect_invalid(MatrixXd::Identity(2, 3), g, b, -0.5, 0.5, "2x3 H");
  expect_invalid(MatrixXd::Identity(3, 3), g, b, -0.5, 0.5, "H larger than g");
  expect_invalid(I, g, Eigen::Vector3d(1.0, 0.0, 0.0), -0.5, 0.5, "b larger than g");
  for (const double bad : {kNaN, kInf, -kInf}) {
    const std::string v = std::to_string(bad);
    VectorXd gg = g, bb = b;
    gg(0) = bad;
    bb(1) = bad;
    MatrixXd H = I;
    H(1, 1) = bad;
    expect_invalid(I, gg, b, -0.5, 0.5, "g(0) = " + v);
    expect_invalid(I, g, bb, -0.5, 0.5, "b(1) = " + v);
    expect_invalid(I, g, b, bad, 0.5, "c = " + v);
    expect_invalid(I, g, b, -0.5, bad, "delta = " + v);
    expect_invalid(H, g, b, -0.5, 0.5, "H(1, 1) = " + v);
  }
  expect_invalid(I, g, b, -0.5, 0.0, "delta = 0");
  expect_invalid(I, g, b, -0.5, -1.0, "delta < 0");
}

// The appendix's dual is for the loss form. Fed the ascent gradient (nu = (lambda c - r) / s, regions
// split at r / c, the dual maximized as in the loss form), it gives infeasible or worse steps in cases 1
// and 2; ours matches the brute force on the same problems.
TEST(CpoStep, SignTrapOfTheLossFormDual) {
  // The worked example: the loss-form formulas give the trust-region step (1, 1) / sqrt(2), which leaves
  // the constraint x1 <= 0.5.
  {
    const Coefficients wrong = loss_form_step(2.0, 1.0, 1.0, -0.5, 0.5);
    const Eigen::Vector2d x_wrong =
        wrong.coef_g * Eigen::Vector2d(1.0, 1.0) + wrong.coef_b * Eigen::Vector2d(1.0, 0.0);
    EXPECT_GT(-0.5 + x_wrong(0), 0.2);  // infeasible by 0.207
    const VectorXd x = solve_linearized_step(MatrixXd::Identity(2, 2), Eigen::Vector2d(1.0, 1.0),
                                             Eigen::Vector2d(1.0, 0.0), -0.5, 0.5);
    EXPECT_LE(-0.5 + x(0), 1e-12);
  }
  std::mt19937_64 rng(11);
  int problems = 0, wrong_infeasible = 0, wrong_worse = 0, wrong_ok = 0;
  for (int i = 0; i < 300; ++i) {
    MatrixXd H, H_inv;
    random_spd(rng, 2, std::pow(10.0, uniform(rng, 0.0, 3.0)), H, H_inv);
    const VectorXd g = normal_vector(rng, 2), b = normal_vector(rng, 2);
    const double delta = uniform(rng, 0.01, 1.0);
    const Eigen::LLT<MatrixXd> llt(H);
    const VectorXd x_g = llt.solve(g), p = llt.solve(b);
    const double q = g.dot(x_g), r = g.dot(p), s = b.dot(p), S = std::sqrt(2.0 * delta * s);
    const double c = (i % 2 == 0 ? -1.0 : 1.0) * uniform(rng, 0.05, 0.95) * S;  // cases 2 and 1
    LinearizedStep info;
    const VectorXd x = solve_linearized_step(H, g, b, c, delta, &info);
    ASSERT_EQ(info.cpo_case, i % 2 == 0 ? CpoCase::kPartlyFeasible : CpoCase::kInfeasibleDual) << i;
    const Reference ref = brute_force_2d(H, g, b, c, delta);
    ASSERT_TRUE(ref.feasible) << i;
    const double f_scale = std::sqrt(2.0 * delta * q), risk_scale = std::abs(c) + S;
    // Ours: feasible and at least as good as every feasible brute-force point.
    EXPECT_LE(c + b.dot(x), kFeasibleTol * risk_scale) << i;
    EXPECT_LE(0.5 * x.dot(H * x), delta * (1.0 + kFeasibleTol)) << i;
    EXPECT_GE(g.dot(x), ref.objective - kObjectiveTol2d * f_scale) << i;
    ++problems;
    const Coefficients wrong = loss_form_step(q, r, s, c, delta);
    const VectorXd x_wrong = wrong.coef_g * x_g + wrong.coef_b * p;
    const bool infeasible = !x_wrong.allFinite() || c + b.dot(x_wrong) > 1e-6 * risk_scale ||
                            0.5 * x_wrong.dot(H * x_wrong) > delta * (1.0 + 1e-6);
    if (infeasible) {
      ++wrong_infeasible;
    } else if (g.dot(x_wrong) < ref.objective - 1e-6 * f_scale) {
      ++wrong_worse;
    } else {
      ++wrong_ok;  // the formulas coincide where r's sign does not matter (e.g. the constraint inactive)
    }
    // A feasible wrong step can never beat ours (ours is optimal).
    if (!infeasible) {
      EXPECT_LE(g.dot(x_wrong), g.dot(x) + kObjectiveTol2d * f_scale) << i;
    }
  }
  std::printf("[ sign trap ] %d problems: loss-form step infeasible %d, feasible but worse %d, as good %d\n",
              problems, wrong_infeasible, wrong_worse, wrong_ok);
  EXPECT_GE(wrong_infeasible + wrong_worse, problems / 2);
  EXPECT_GE(wrong_infeasible, 30);
}

}  // namespace
}  // namespace kerb::algorithms
