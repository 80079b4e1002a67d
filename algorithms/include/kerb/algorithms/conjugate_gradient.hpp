// Conjugate gradient for A x = b with A symmetric positive definite, given only as a product v -> A v
// (Hestenes and Stiefel 1952; Nocedal and Wright, Algorithm 5.2). TRPO and CPO solve H x = g this way
// with H the Fisher matrix, 10 to 15 iterations, from x = 0.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace kerb::algorithms {

/// Scratch of conjugate_gradient(): sized on first use, reused afterwards (no allocation then).
struct CgWorkspace {
  Eigen::VectorXd residual;   ///< r = b - A x
  Eigen::VectorXd direction;  ///< the search direction d
  Eigen::VectorXd product;    ///< A d
};

/// What a conjugate-gradient solve did.
struct CgResult {
  int iterations = 0;          ///< products A d computed
  double residual_norm = 0.0;  ///< |b - A x| at the end
  bool finite = true;          ///< false if a non-finite value appeared (x is then not usable)
};

/// Solves A x = b from x = 0 with at most `max_iterations` iterations, stopping early once |r|^2 <=
/// tolerance^2 |b|^2 (tolerance relative to |b|). `apply(v, out)` writes A v into out (both sized like
/// b; out never aliases v). x is resized to b's size.
template <typename Apply>
CgResult conjugate_gradient(Apply&& apply, const Eigen::Ref<const Eigen::VectorXd>& b, int max_iterations,
                            double tolerance, Eigen::VectorXd& x, CgWorkspace& ws) {
  CgResult out;
  x.setZero(b.size());
  ws.residual = b;
  ws.direction = b;
  ws.product.resize(b.size());
  double rr = ws.residual.squaredNorm();
  const double stop = tolerance * tolerance * rr;
  for (int k = 0; k < max_iterations && rr > stop; ++k) {
    apply(ws.direction, ws.product);
    ++out.iterations;
    const double curvature = ws.direction.dot(ws.product);
    if (!std::isfinite(curvature) || !(curvature > 0.0)) {
      // A non-positive curvature means A is not positive definite (or the product is broken).
      out.finite = std::isfinite(curvature);
      break;
    }
    const double alpha = rr / curvature;
    x.noalias() += alpha * ws.direction;
    ws.residual.noalias() -= alpha * ws.product;
    const double rr_next = ws.residual.squaredNorm();
    ws.direction = ws.residual + (rr_next / rr) * ws.direction;
    rr = rr_next;
  }
  out.residual_norm = std::sqrt(rr);
  out.finite = out.finite && std::isfinite(out.residual_norm) && x.allFinite();
  return out;
}

}  // namespace kerb::algorithms
