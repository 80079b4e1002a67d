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

const sim::KeyTable<LagrangianConfig>& lagrangian_keys() {
  using C = LagrangianConfig;
  static const sim::KeyTable<C> keys =
      sim::KeyTable<C>()
          .real("lagrangian.initial", &C::initial, 0.0, 1e6, "", "lambda at the first update (omnisafe: 0.001)")
          .real("lagrangian.learning_rate", &C::learning_rate, 0.0, 1e6, "",
                "eta: lambda <- clamp(lambda + eta (J_risk - limit), 0, max) before every update")
          .real("lagrangian.max", &C::max, 0.0, 1e9, "", "upper bound of lambda (omnisafe's PID penalty_max: 100)");
  return keys;
}

const sim::KeyTable<PidConfig>& pid_keys() {
  using C = PidConfig;
  static const sim::KeyTable<C> keys =
      sim::KeyTable<C>()
          .real("pid.kp", &C::kp, 0.0, 1e6, "", "proportional gain on the smoothed error (omnisafe's CPPOPID: 0.1)")
          .real("pid.ki", &C::ki, 0.0, 1e6, "", "integral gain (omnisafe: 0.01)")
          .real("pid.kd", &C::kd, 0.0, 1e6, "", "derivative gain on the rise of the smoothed J_risk (omnisafe: 0.01)")
          .integer("pid.derivative_delay", &C::derivative_delay, 1, 100000, "updates",
                   "updates between the two smoothed J_risk the derivative compares (omnisafe: 10)")
          .real("pid.p_smoothing", &C::p_smoothing, 0.0, 0.999999, "", "moving-average factor of the error (omnisafe: 0.95)")
          .real("pid.d_smoothing", &C::d_smoothing, 0.0, 0.999999, "",
                "moving-average factor of J_risk for the derivative (omnisafe: 0.95)")
          .real("pid.initial", &C::initial, 0.0, 1e6, "", "the integral term's initial value")
          .real("pid.max", &C::max, 0.0, 1e9, "", "upper bound of lambda (omnisafe: 100)");
  return keys;
}

LagrangianConfig load_lagrangian_config(sim::Config& cfg) {
  LagrangianConfig c;
  lagrangian_keys().read(cfg, c);
  if (c.initial > c.max) throw sim::ConfigError("lagrangian.initial: must be at most lagrangian.max");
  return c;
}

PidConfig load_pid_config(sim::Config& cfg) {
  PidConfig c;
  pid_keys().read(cfg, c);
  if (c.initial > c.max) throw sim::ConfigError("pid.initial: must be at most pid.max");
  return c;
}

std::vector<std::pair<std::string, double>> RiskMultiplier::diagnostics() const { return {}; }

LagrangeMultiplier::LagrangeMultiplier(const LagrangianConfig& config, double risk_limit)
    : RiskMultiplier(risk_limit, config.initial), config_(config) {
  check_limit(risk_limit);
  lagrangian_keys().check(config);
  if (!(config.initial <= config.max))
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
  pid_keys().check(config);
  if (!(config.initial <= config.max))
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

void penalize_advantages(Eigen::VectorXd& advantages, std::span<const Eigen::VectorXd> risk_advantages,
                         std::span<const double> lambdas, Eigen::VectorXd& scratch) {
  if (advantages.size() == 0) return;
  double sum = 0.0;
  for (std::size_t i = 0; i < lambdas.size(); ++i) {
    if (lambdas[i] == 0.0) continue;
    standardize(risk_advantages[i], scratch);
    advantages -= lambdas[i] * scratch;
    sum += lambdas[i];
  }
  if (sum != 0.0) advantages /= 1.0 + sum;
}

RiskPenalty::RiskPenalty(std::vector<std::unique_ptr<RiskMultiplier>> multipliers, Constraints constraints)
    : multipliers_(std::move(multipliers)), constraints_(std::move(constraints)) {
  if (multipliers_.empty()) return;
  constraints_.check();
  if (multipliers_.size() != constraints_.size())
    throw std::invalid_argument("RiskPenalty: one multiplier per constraint");
  for (const auto& m : multipliers_)
    if (!m) throw std::invalid_argument("RiskPenalty: a multiplier is null");
  lambdas_.assign(multipliers_.size(), 0.0);
  j_risk_.assign(multipliers_.size(), 0.0);
}

RiskPenalty RiskPenalty::single(std::unique_ptr<RiskMultiplier> multiplier) {
  if (!multiplier) return RiskPenalty();
  const double limit = multiplier->risk_limit();
  std::vector<std::unique_ptr<RiskMultiplier>> one;
  one.push_back(std::move(multiplier));
  return RiskPenalty(std::move(one), Constraints::single(limit));
}

void RiskPenalty::apply(const Eigen::VectorXd& j_risk, Eigen::VectorXd& advantages,
                        std::span<const Eigen::VectorXd> risk_advantages) {
  if (multipliers_.empty()) return;
  if (static_cast<std::size_t>(j_risk.size()) != multipliers_.size() || risk_advantages.size() != multipliers_.size())
    throw std::invalid_argument("RiskPenalty: the samples' constraints differ from the multipliers'");
  for (std::size_t i = 0; i < multipliers_.size(); ++i) {
    j_risk_[i] = j_risk(static_cast<Eigen::Index>(i));
    lambdas_[i] = multipliers_[i]->update(j_risk_[i]);
  }
  penalize_advantages(advantages, risk_advantages, lambdas_, scratch_);
}

void RiskPenalty::append_diagnostics(std::vector<std::pair<std::string, double>>& extra) const {
  for (std::size_t i = 0; i < multipliers_.size(); ++i) {
    const std::string suffix = constraints_.suffix(i);
    extra.emplace_back("lagrange_multiplier" + suffix, lambdas_[i]);
    extra.emplace_back("j_risk" + suffix, j_risk_[i]);
    for (auto& [name, value] : multipliers_[i]->diagnostics()) extra.emplace_back(name + suffix, value);
  }
}

AlgorithmState RiskPenalty::state() const {
  AlgorithmState out;
  for (std::size_t i = 0; i < multipliers_.size(); ++i)
    for (auto& [name, values] : multipliers_[i]->state()) out.emplace_back(name + constraints_.suffix(i), values);
  return out;
}

void RiskPenalty::restore(const AlgorithmState& state, std::string_view algorithm) {
  if (multipliers_.empty()) {
    require_no_state(algorithm, state);
    return;
  }
  // Each multiplier its own entries, told apart by their suffixes (constraint 0: none).
  std::vector<AlgorithmState> parts(multipliers_.size());
  for (const auto& [name, values] : state) {
    std::size_t owner = 0;
    std::string base = name;
    for (std::size_t i = 1; i < multipliers_.size(); ++i) {
      const std::string suffix = constraints_.suffix(i);
      if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
        owner = i;
        base = name.substr(0, name.size() - suffix.size());
      }
    }
    parts[owner].emplace_back(base, values);
  }
  for (std::size_t i = 0; i < multipliers_.size(); ++i) multipliers_[i]->restore(parts[i]);
}

}  // namespace kerb::algorithms
