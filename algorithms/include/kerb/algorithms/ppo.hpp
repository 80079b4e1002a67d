// Proximal Policy Optimization with the clipped surrogate (Schulman et al. 2017, eq. 7), as the
// paper's comparison uses it (Wen et al., Sec. III-A: epsilon = 0.2, policy learning rate 1e-4).
#pragma once

#include "kerb/agents/adam.hpp"
#include <memory>
#include <string>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"

namespace kerb::algorithms {

/// PPO's settings (config section [ppo]).
struct PpoConfig {
  double clip = 0.2;            ///< epsilon of the clipped ratio (paper: 0.2)
  double learning_rate = 1e-4;  ///< policy Adam step size (paper: 1e-4)
  int epochs = 10;              ///< passes over the iteration's samples
  Eigen::Index minibatch = 64;  ///< samples per gradient step (the paper's 4 learners x 16 steps = 64)
  double entropy_coef = 0.0;    ///< weight of the entropy bonus
  double max_grad_norm = 0.5;   ///< gradient-norm clip of the policy's Adam (0: off)
  double target_kl = 0.0;       ///< stop the epochs early once the mean KL exceeds 1.5 x this (0: off)
};

/// The [ppo] keys (ppo.clip, ppo.learning_rate, ...): their bounds, units and doc lines.
const sim::KeyTable<PpoConfig>& ppo_keys();

/// Reads the [ppo] keys. Throws sim::ConfigError naming the key.
PpoConfig load_ppo_config(sim::Config& config);

/// The clipped surrogate L = mean_i min(rho_i A_i, clip(rho_i, 1 - eps, 1 + eps) A_i), rho_i =
/// pi(a_i | s_i) / pi_old(a_i | s_i), and ADDS its gradient with respect to the policy parameters into
/// grad (where the clip binds the term is constant: zero gradient). Returns L; writes the share of
/// samples where the clip binds into clip_fraction.
double clipped_surrogate(const agents::GaussianPolicy& policy,
                         const Eigen::Ref<const Eigen::MatrixXd>& states,
                         const Eigen::Ref<const Eigen::MatrixXd>& actions,
                         const Eigen::Ref<const Eigen::VectorXd>& old_log_probs,
                         const Eigen::Ref<const Eigen::VectorXd>& advantages, double clip,
                         agents::PolicyWorkspace& ws, Eigen::VectorXd& weights,
                         Eigen::Ref<Eigen::VectorXd> grad, double& clip_fraction);

/// The value of clipped_surrogate() from the log-probabilities of the new policy, without its gradient.
double clipped_surrogate_value(const Eigen::Ref<const Eigen::VectorXd>& log_probs,
                               const Eigen::Ref<const Eigen::VectorXd>& old_log_probs,
                               const Eigen::Ref<const Eigen::VectorXd>& advantages, double clip);

/// PPO on the pooled samples of all learners (advantages standardized over the pool). Without a
/// multiplier it ignores the risk (the paper's unconstrained reference; the trainer still fits and logs
/// the risk critic). With one it is a Lagrangian method (ppo-lag, pid-lag): each update first moves the
/// multiplier with the pool's J_risk, then steps on the penalized advantages (lagrangian.hpp).
///
/// Diagnostics: clip_fraction; with multipliers also, per constraint (RiskPenalty::append_diagnostics),
/// lagrange_multiplier (the lambda of this step), j_risk (the pool's) and the multiplier's own (pid_p,
/// pid_i, pid_d).
class Ppo final : public Algorithm {
 public:
  /// PPO for a policy of `param_count` parameters, named `name` ("ppo", "ppo-lag", "pid-lag"), with an
  /// optional multiplier on a single constraint. Throws std::invalid_argument on bad settings.
  Ppo(Eigen::Index param_count, const PpoConfig& config, std::unique_ptr<RiskMultiplier> multiplier = nullptr,
      std::string name = "ppo");
  /// The same with a penalty of one multiplier per constraint (or none).
  Ppo(Eigen::Index param_count, const PpoConfig& config, RiskPenalty penalty, std::string name);
  std::string_view name() const override { return name_; }
  AlgorithmState state() const override { return penalty_.state(); }
  void restore(const AlgorithmState& state) override { penalty_.restore(state, name_); }
  /// The policy's Adam: policy_adam.step_count, policy_adam.first_moment, policy_adam.second_moment.
  agents::NamedWords resume_state() const override;
  void restore_resume_state(const agents::NamedWords& state) override;
  /// The first constraint's multiplier, or nullptr for plain PPO.
  const RiskMultiplier* multiplier() const { return penalty_.active() ? &penalty_.multiplier(0) : nullptr; }
  UpdateDiagnostics update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                           sim::Rng& rng) override;
  /// Settings.
  const PpoConfig& config() const { return config_; }

 private:
  PpoConfig config_;
  RiskPenalty penalty_;  // ppo-lag's and pid-lag's multiplier; none for PPO
  std::string name_;
  agents::Adam adam_;
  agents::PolicyWorkspace ws_;       // minibatch passes
  agents::PolicyWorkspace pool_ws_;  // whole-pool passes: a workspace of their own, never resized between
                                     // the two sizes (each resize reallocates its large buffers)
  // Pooled samples of the current update and minibatch scratch, kept to avoid reallocation.
  PooledSamples samples_;
  Eigen::MatrixXd mb_states_, mb_actions_;
  Eigen::VectorXd mb_old_log_probs_, mb_advantages_, weights_, grad_, entropy_grad_;
  std::vector<Eigen::Index> order_;
};

}  // namespace kerb::algorithms
