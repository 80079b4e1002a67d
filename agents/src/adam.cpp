// Adam on a flat vector (see adam.hpp).
#include "kerb/agents/adam.hpp"

#include <cmath>
#include <stdexcept>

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
  m_ = b1 * m_ + ((1.0 - b1) * scale) * grad;
  v_ = b2 * v_ + ((1.0 - b2) * scale * scale) * grad.cwiseAbs2();
  // theta -= alpha m_hat / (sqrt(v_hat) + eps), with the bias corrections m_hat = m / (1 - b1^t) and
  // v_hat = v / (1 - b2^t) of Algorithm 1.
  const double c1 = 1.0 - std::pow(b1, static_cast<double>(t_));
  const double c2 = 1.0 - std::pow(b2, static_cast<double>(t_));
  params.array() -= config_.learning_rate * (m_.array() / c1) / ((v_.array() / c2).sqrt() + config_.epsilon);
  return true;
}

}  // namespace kerb::agents
