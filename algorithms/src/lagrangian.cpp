// The risk multipliers of the Lagrangian baselines (see lagrangian.hpp).
#include "kerb/algorithms/lagrangian.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace kerb::algorithms {
namespace {

bool finite(double v) { return std::isfinite(v); }

// The entry `name` of `state`, of `size` values. Throws std::invalid_argument naming what is wrong.
const std::vector<double>& entry(const AlgorithmState& state, const std::string& name, std::size_t size) {
  for (const auto& [key, values] : state) {
    if (key != name) continue;
    if (values.size() != size)
      throw std::invalid_argument("algorithm state '" + name + "': " + std::to_string(values.size()) +
                                  " values, expected " + std::to_string(size));
    for (const double v : values)
      if (!finite(v)) throw std::invalid_argument("algorithm state '" + name + "': a non-finite value");
    return values;
  }
  throw std::invalid_argument("algorithm state: no entry '" + name + "'");
}

void only_known(const AlgorithmState& state, std::initializer_list<const char*> names) {
  for (const auto& [key, values] : state) {
    bool known = false;
    for (const char* n : names) known = known || key == n;
    if (!known) throw std::invalid_argument("algorithm state: unknown entry '" + key + "'");
  }
}

void check_limit(double risk_limit) {
  if (!finite(risk_limit)) throw std::invalid_argument("train.risk_limit must be finite");
}

}  // namespace

LagrangianConfig load_lagrangian_config(sim::Config& cfg) {
  LagrangianConfig c;
  c.initial = cfg.get_double("lagrangian.initial", c.initial, 0.0, 1e6);
  c.learning_rate = cfg.get_double("lagrangian.learning_rate", c.learning_rate, 0.0, 1e6);
  c.max = cfg.get_double("lagrangian.max", c.max, 0.0, 1e9);
  if (c.initial > c.max) throw sim::ConfigError("lagrangian.initial: must be at most lagrangian.max");
  return c;
}

PidConfig load_pid_config(sim::Config& cfg) {
  PidConfig c;
  c.kp = cfg.get_double("pid.kp", c.kp, 0.0, 1e6);
  c.ki = cfg.get_double("pid.ki", c.ki, 0.0, 1e6);
  c.kd = cfg.get_double("pid.kd", c.kd, 0.0, 1e6);
  c.derivative_delay = static_cast<int>(cfg.get_int("pid.derivative_delay", c.derivative_delay, 1, 100000));
  c.p_smoothing = cfg.get_double("pid.p_smoothing", c.p_smoothing, 0.0, 0.999999);
  c.d_smoothing = cfg.get_double("pid.d_smoothing", c.d_smoothing, 0.0, 0.999999);
  c.initial = cfg.get_double("pid.initial", c.initial, 0.0, 1e6);
  c.max = cfg.get_double("pid.max", c.max, 0.0, 1e9);
  if (c.initial > c.max) throw sim::ConfigError("pid.initial: must be at most pid.max");
  return c;
}

std::vector<std::pair<std::string, double>> RiskMultiplier::diagnostics() const { return {}; }

LagrangeMultiplier::LagrangeMultiplier(const LagrangianConfig& config, double risk_limit)
    : RiskMultiplier(risk_limit, config.initial), config_(config) {
  check_limit(risk_limit);
  if (!(config.learning_rate >= 0.0) || !finite(config.learning_rate))
    throw std::invalid_argument("lagrangian.learning_rate must be finite and >= 0");
  if (!(config.max >= 0.0) || !finite(config.max)) throw std::invalid_argument("lagrangian.max must be >= 0");
  if (!(config.initial >= 0.0 && config.initial <= config.max))
    throw std::invalid_argument("lagrangian.initial must be in [0, lagrangian.max]");
}

double LagrangeMultiplier::update(double j_risk) {
  if (finite(j_risk)) lambda_ = std::clamp(lambda_ + config_.learning_rate * (j_risk - risk_limit_), 0.0, config_.max);
  return lambda_;
}

AlgorithmState LagrangeMultiplier::state() const { return {{"lagrangian.lambda", {lambda_}}}; }

void LagrangeMultiplier::restore(const AlgorithmState& state) {
  only_known(state, {"lagrangian.lambda"});
  const double lambda = entry(state, "lagrangian.lambda", 1)[0];
  if (!(lambda >= 0.0 && lambda <= config_.max))
    throw std::invalid_argument("algorithm state 'lagrangian.lambda': outside [0, lagrangian.max]");
  lambda_ = lambda;
}

PidMultiplier::PidMultiplier(const PidConfig& config, double risk_limit)
    : RiskMultiplier(risk_limit, 0.0), config_(config), integral_(config.initial) {
  check_limit(risk_limit);
  for (const double v : {config.kp, config.ki, config.kd})
    if (!(v >= 0.0) || !finite(v)) throw std::invalid_argument("pid.kp, pid.ki and pid.kd must be finite and >= 0");
  if (config.derivative_delay < 1) throw std::invalid_argument("pid.derivative_delay must be >= 1");
  if (!(config.p_smoothing >= 0.0 && config.p_smoothing < 1.0) ||
      !(config.d_smoothing >= 0.0 && config.d_smoothing < 1.0))
    throw std::invalid_argument("pid.p_smoothing and pid.d_smoothing must be in [0, 1)");
  if (!(config.max >= 0.0) || !finite(config.max)) throw std::invalid_argument("pid.max must be >= 0");
  if (!(config.initial >= 0.0 && config.initial <= config.max))
    throw std::invalid_argument("pid.initial must be in [0, pid.max]");
  // Before any update lambda is the integral's initial value, as for the plain multiplier.
  lambda_ = config.initial;
  history_.push_back(0.0);  // omnisafe starts the derivative's history at 0
}

double PidMultiplier::update(double j_risk) {
  if (!finite(j_risk)) return lambda_;
  const double error = j_risk - risk_limit_;
  // The integral is kept in [0, max] (omnisafe bounds it below only): no wind-up past the bound.
  integral_ = std::clamp(integral_ + config_.ki * error, 0.0, config_.max);
  proportional_ = config_.p_smoothing * proportional_ + (1.0 - config_.p_smoothing) * error;
  smoothed_risk_ = config_.d_smoothing * smoothed_risk_ + (1.0 - config_.d_smoothing) * j_risk;
  derivative_ = std::max(0.0, smoothed_risk_ - history_.front());
  // With kp = kd = 0 this is exactly clamp(integral_): the plain multiplier's lambda + eta e.
  lambda_ = std::clamp(config_.kp * proportional_ + integral_ + config_.kd * derivative_, 0.0, config_.max);
  history_.push_back(smoothed_risk_);
  if (history_.size() > static_cast<std::size_t>(config_.derivative_delay)) history_.pop_front();
  return lambda_;
}

AlgorithmState PidMultiplier::state() const {
  return {{"pid.lambda", {lambda_}},
          {"pid.integral", {integral_}},
          {"pid.proportional", {proportional_}},
          {"pid.smoothed_risk", {smoothed_risk_}},
          {"pid.derivative", {derivative_}},
          {"pid.history", std::vector<double>(history_.begin(), history_.end())}};
}

void PidMultiplier::restore(const AlgorithmState& state) {
  only_known(state, {"pid.lambda", "pid.integral", "pid.proportional", "pid.smoothed_risk", "pid.derivative",
                     "pid.history"});
  std::size_t history_size = 0;
  for (const auto& [key, values] : state)
    if (key == "pid.history") history_size = values.size();
  if (history_size < 1 || history_size > static_cast<std::size_t>(config_.derivative_delay))
    throw std::invalid_argument("algorithm state 'pid.history': " + std::to_string(history_size) +
                                " values, expected 1 to pid.derivative_delay");
  const double lambda = entry(state, "pid.lambda", 1)[0];
  const double integral = entry(state, "pid.integral", 1)[0];
  if (!(lambda >= 0.0 && lambda <= config_.max) || !(integral >= 0.0 && integral <= config_.max))
    throw std::invalid_argument("algorithm state 'pid.lambda' or 'pid.integral': out of range");
  const std::vector<double>& history = entry(state, "pid.history", history_size);
  lambda_ = lambda;
  integral_ = integral;
  proportional_ = entry(state, "pid.proportional", 1)[0];
  smoothed_risk_ = entry(state, "pid.smoothed_risk", 1)[0];
  derivative_ = entry(state, "pid.derivative", 1)[0];
  history_.assign(history.begin(), history.end());
}

std::vector<std::pair<std::string, double>> PidMultiplier::diagnostics() const {
  return {{"pid_p", proportional_}, {"pid_i", integral_}, {"pid_d", derivative_}};
}

void penalize_advantages(Eigen::VectorXd& advantages, const Eigen::VectorXd& risk_advantages, double lambda,
                         Eigen::VectorXd& scratch) {
  if (lambda == 0.0 || advantages.size() == 0) return;
  standardize(risk_advantages, scratch);
  advantages = (advantages - lambda * scratch) / (1.0 + lambda);
}

void RiskPenalty::apply(double j_risk, Eigen::VectorXd& advantages, const Eigen::VectorXd& risk_advantages) {
  if (!multiplier_) return;
  j_risk_ = j_risk;
  lambda_ = multiplier_->update(j_risk);
  penalize_advantages(advantages, risk_advantages, lambda_, scratch_);
}

void RiskPenalty::append_diagnostics(std::vector<std::pair<std::string, double>>& extra) const {
  if (!multiplier_) return;
  extra.emplace_back("lagrange_multiplier", lambda_);
  extra.emplace_back("j_risk", j_risk_);
  for (auto& d : multiplier_->diagnostics()) extra.push_back(std::move(d));
}

void RiskPenalty::restore(const AlgorithmState& state, std::string_view algorithm) {
  if (multiplier_) {
    multiplier_->restore(state);
  } else {
    require_no_state(algorithm, state);
  }
}

}  // namespace kerb::algorithms
