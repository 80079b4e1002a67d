// Adam on a flat vector (see adam.hpp).
#include "kerb/agents/adam.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace kerb::agents {
namespace {

void check(const AdamConfig& c) {
  auto in_unit = [](double b) { return std::isfinite(b) && b >= 0.0 && b < 1.0; };
  if (!std::isfinite(c.learning_rate) || !(c.learning_rate > 0.0)) {
    throw std::invalid_argument("Adam: learning_rate must be finite and > 0");
  }
  if (!in_unit(c.beta1) || !in_unit(c.beta2))
    throw std::invalid_argument("Adam: beta1 and beta2 must be in [0, 1)");
  if (!std::isfinite(c.epsilon) || !(c.epsilon > 0.0))
    throw std::invalid_argument("Adam: epsilon must be > 0");
  if (!std::isfinite(c.max_grad_norm) || c.max_grad_norm < 0.0) {
    throw std::invalid_argument("Adam: max_grad_norm must be finite and >= 0 (0: no clip)");
  }
}

}  // namespace

Adam::Adam(Eigen::Index size, AdamConfig config) : config_(config) {
  check(config_);
  if (size < 0) throw std::invalid_argument("Adam: negative size");
  m_.setZero(size);
  v_.setZero(size);
}

void Adam::set_learning_rate(double learning_rate) {
  AdamConfig c = config_;
  c.learning_rate = learning_rate;
  check(c);
  config_ = c;
}

void Adam::restore(std::int64_t step_count, const Eigen::VectorXd& first_moment,
                   const Eigen::VectorXd& second_moment) {
  if (step_count < 0) throw std::invalid_argument("Adam::restore: negative step count");
  if (first_moment.size() != size() || second_moment.size() != size())
    throw std::invalid_argument("Adam::restore: moments of " + std::to_string(first_moment.size()) + " and " +
                                std::to_string(second_moment.size()) + " entries, the optimizer has " +
                                std::to_string(size()));
  if (!first_moment.allFinite() || !second_moment.allFinite() || (second_moment.array() < 0.0).any())
    throw std::invalid_argument("Adam::restore: non-finite moments or a negative second moment");
  m_ = first_moment;
  v_ = second_moment;
  t_ = step_count;
}

void Adam::reset() {
  m_.setZero();
  v_.setZero();
  t_ = 0;
}

bool Adam::step(Eigen::Ref<Eigen::VectorXd> params, const Eigen::Ref<const Eigen::VectorXd>& grad) {
  if (params.size() != size() || grad.size() != size()) {
    throw std::invalid_argument("Adam::step: params and grad must have size() entries");
  }
  const double norm = grad.norm();
  if (!std::isfinite(norm)) return false;  // a NaN or inf entry (or an overflowing norm)
  last_grad_norm_ = norm;
  const double scale =
      config_.max_grad_norm > 0.0 && norm > config_.max_grad_norm ? config_.max_grad_norm / norm : 1.0;
  ++t_;
  const double b1 = config_.beta1, b2 = config_.beta2;
  // theta -= alpha m_hat / (sqrt(v_hat) + eps), with the bias corrections m_hat = m / (1 - b1^t) and
  // v_hat = v / (1 - b2^t) of Algorithm 1, reordered as Kingma and Ba suggest in Sec. 2 (one division
  // per entry; eps scaled so the result is the same): alpha_t = alpha sqrt(1 - b2^t) / (1 - b1^t),
  // theta -= alpha_t m / (sqrt(v) + eps sqrt(1 - b2^t)). One fused pass over the four vectors.
  const double c1 = 1.0 - std::pow(b1, static_cast<double>(t_));
  const double sqrt_c2 = std::sqrt(1.0 - std::pow(b2, static_cast<double>(t_)));
  const double step = config_.learning_rate * sqrt_c2 / c1, eps = config_.epsilon * sqrt_c2;
  const double g1 = (1.0 - b1) * scale, g2 = (1.0 - b2) * scale * scale;
  double* m = m_.data();
  double* v = v_.data();
  double* p = params.data();
  const double* g = grad.data();
  for (Eigen::Index i = 0; i < size(); ++i) {
    m[i] = b1 * m[i] + g1 * g[i];
    v[i] = b2 * v[i] + g2 * (g[i] * g[i]);
    p[i] -= step * m[i] / (std::sqrt(v[i]) + eps);
  }
  return true;
}

}  // namespace kerb::agents
