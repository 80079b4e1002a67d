// Lagrange multipliers on the risk constraint J_risk <= d_limit, for the Lagrangian baselines
// (ppo-lag, trpo-lag, pid-lag): the policy step maximizes the penalized advantage
// (A - lambda A_risk) / (1 + lambda), both advantages standardized over the update's samples (omnisafe's
// Lagrangian PPO and TRPO; safety-starter-agents divides by 1 + lambda too), and lambda follows the
// constraint's error e = J_risk - d_limit once per update, before the step.
//
// - The plain multiplier: projected gradient ascent on the dual, lambda <- clamp(lambda + eta e, 0,
//   lambda_max) (Stooke, Achiam, Abbeel 2020, "Responsive Safety in Reinforcement Learning by PID
//   Lagrangian Methods", Algorithm 1; omnisafe takes the same gradient with Adam instead).
// - The PID multiplier (ibid., Algorithm 2, with the smoothing of omnisafe's PIDLagrangian):
//   I <- clamp(I + K_i e, 0, lambda_max); P <- alpha_p P + (1 - alpha_p) e; D_j <- alpha_d D_j + (1 - alpha_d) J_risk;
//   lambda = clamp(K_p P + I + K_d max(0, D_j - D_{j - delay}), 0, lambda_max). With K_p = K_d = 0 it is
//   the plain multiplier with eta = K_i and the same initial value, to the bit.
#pragma once

#include <Eigen/Core>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"

namespace kerb::algorithms {

/// The plain multiplier's settings (config section [lagrangian]).
struct LagrangianConfig {
  double initial = 0.0;         ///< lambda at the first update (omnisafe: 0.001; safety-starter-agents: 1)
  double learning_rate = 0.01;  ///< eta, per update and per unit of J_risk error
  double max = 100.0;           ///< upper bound of lambda (omnisafe's PID penalty_max: 100)
};

/// The PID multiplier's settings (config section [pid]).
struct PidConfig {
  double kp = 0.1;          ///< proportional gain (omnisafe's CPPOPID: 0.1)
  double ki = 0.01;         ///< integral gain (omnisafe: 0.01)
  double kd = 0.01;         ///< derivative gain (omnisafe: 0.01)
  int derivative_delay = 10;  ///< updates between the two smoothed J_risk the derivative compares (omnisafe: 10)
  double p_smoothing = 0.95;  ///< alpha_p of the error's moving average (omnisafe: 0.95)
  double d_smoothing = 0.95;  ///< alpha_d of J_risk's moving average for the derivative (omnisafe: 0.95)
  double initial = 0.0;     ///< the integral term's initial value: lambda before any error
  double max = 100.0;       ///< upper bound of lambda (omnisafe's penalty_max: 100)
};

/// Reads [lagrangian] (lagrangian.initial, lagrangian.learning_rate, lagrangian.max). Throws
/// sim::ConfigError naming the key.
LagrangianConfig load_lagrangian_config(sim::Config& config);

/// The [lagrangian] keys: their bounds, units and doc lines.
const sim::KeyTable<LagrangianConfig>& lagrangian_keys();
/// The [pid] keys.
const sim::KeyTable<PidConfig>& pid_keys();

/// Reads [pid] (pid.kp, pid.ki, pid.kd, pid.derivative_delay, pid.p_smoothing, pid.d_smoothing,
/// pid.initial, pid.max). Throws sim::ConfigError naming the key.
PidConfig load_pid_config(sim::Config& config);

/// A multiplier lambda >= 0 on the constraint J_risk <= d_limit, updated once per policy update.
class RiskMultiplier {
 public:
  virtual ~RiskMultiplier() = default;
  /// Updates lambda from this update's J_risk and returns it.
  virtual double update(double j_risk) = 0;
  /// The current lambda.
  double value() const { return lambda_; }
  /// The safe limit d_limit.
  double risk_limit() const { return risk_limit_; }
  /// Everything update() depends on, named, for checkpoints.
  virtual AlgorithmState state() const = 0;
  /// Restores state(). Throws std::invalid_argument naming a missing, unknown or ill-sized entry.
  virtual void restore(const AlgorithmState& state) = 0;
  /// Extra diagnostics (name, value) after update(), the same names every update.
  virtual std::vector<std::pair<std::string, double>> diagnostics() const;

 protected:
  explicit RiskMultiplier(double risk_limit, double initial) : risk_limit_(risk_limit), lambda_(initial) {}
  double risk_limit_;
  double lambda_;
};

/// lambda <- clamp(lambda + eta (J_risk - d_limit), 0, lambda_max).
class LagrangeMultiplier final : public RiskMultiplier {
 public:
  /// Throws std::invalid_argument on bad settings or a non-finite limit.
  LagrangeMultiplier(const LagrangianConfig& config, double risk_limit);
  double update(double j_risk) override;
  AlgorithmState state() const override;
  void restore(const AlgorithmState& state) override;

 private:
  LagrangianConfig config_;
};

/// The PID Lagrangian of Stooke et al. 2020 (see the file comment).
class PidMultiplier final : public RiskMultiplier {
 public:
  /// Throws std::invalid_argument on bad settings or a non-finite limit.
  PidMultiplier(const PidConfig& config, double risk_limit);
  double update(double j_risk) override;
  AlgorithmState state() const override;
  void restore(const AlgorithmState& state) override;
  std::vector<std::pair<std::string, double>> diagnostics() const override;
  /// The integral term I (K_i included).
  double integral() const { return integral_; }
  /// The smoothed error P.
  double proportional() const { return proportional_; }
  /// The derivative term's max(0, D_j - D_{j - delay}) of the last update.
  double derivative() const { return derivative_; }

 private:
  PidConfig config_;
  double integral_, proportional_ = 0.0, smoothed_risk_ = 0.0, derivative_ = 0.0;
  std::deque<double> history_;  // the last derivative_delay smoothed J_risk, oldest first
};

/// The penalized advantages (A - sum_i lambda_i A_risk_i) / (1 + sum_i lambda_i) of omnisafe's Lagrangian
/// methods, into `advantages`: A as given (already standardized by the caller), each A_risk_i
/// standardized over the samples (mean 0, std 1; into `scratch`). Constraints with lambda_i = 0 drop out;
/// with every lambda_i = 0 the advantages stay as they are, to the bit.
void penalize_advantages(Eigen::VectorXd& advantages, std::span<const Eigen::VectorXd> risk_advantages,
                         std::span<const double> lambdas, Eigen::VectorXd& scratch);

/// The Lagrangian part of an update, as PPO and TRPO share it: optional multipliers, one per constraint,
/// moved by the update's pooled J_risk_i before the step, and the advantages they penalize. Without
/// multipliers every call is a no-op and the state is empty.
class RiskPenalty {
 public:
  /// No penalty.
  RiskPenalty() = default;
  /// A penalty from `multipliers` (one per constraint of `constraints`, in order; empty: none).
  RiskPenalty(std::vector<std::unique_ptr<RiskMultiplier>> multipliers, Constraints constraints);
  /// A penalty on one constraint (Constraints::single) from `multiplier` (nullptr: none).
  static RiskPenalty single(std::unique_ptr<RiskMultiplier> multiplier);
  /// True with multipliers.
  bool active() const { return !multipliers_.empty(); }
  /// Constraint i's multiplier (i < constraints when active()).
  const RiskMultiplier& multiplier(std::size_t i) const { return *multipliers_[i]; }
  /// Moves each lambda_i with `j_risk(i)` and penalizes `advantages` (already standardized) with them.
  void apply(const Eigen::VectorXd& j_risk, Eigen::VectorXd& advantages,
             std::span<const Eigen::VectorXd> risk_advantages);
  /// Appends, per constraint (names suffixed as Constraints::suffix), lagrange_multiplier (the lambda of
  /// the last apply()), j_risk (the J_risk that moved it) and the multiplier's own diagnostics; nothing
  /// without multipliers.
  void append_diagnostics(std::vector<std::pair<std::string, double>>& extra) const;
  /// The multipliers' states, entries suffixed per constraint (empty without multipliers).
  AlgorithmState state() const;
  /// Restores state(); without multipliers only an empty state, else std::invalid_argument naming
  /// `algorithm`.
  void restore(const AlgorithmState& state, std::string_view algorithm);

 private:
  std::vector<std::unique_ptr<RiskMultiplier>> multipliers_;
  Constraints constraints_;
  std::vector<double> lambdas_, j_risk_;
  Eigen::VectorXd scratch_;  // the standardized risk advantages
};

/// One multiplier per constraint, made by `make(limit_i)`.
template <class Make>
std::vector<std::unique_ptr<RiskMultiplier>> multipliers_for(const Constraints& constraints, Make&& make) {
  std::vector<std::unique_ptr<RiskMultiplier>> out;
  for (const double limit : constraints.limits) out.push_back(make(limit));
  return out;
}

}  // namespace kerb::algorithms
