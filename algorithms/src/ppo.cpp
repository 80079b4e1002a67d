#include "kerb/algorithms/ppo.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

namespace kerb::algorithms {
namespace {

// One sample's term of the clipped surrogate, min(rho A, clip(rho) A): the clipped term exactly when the
// clip binds on the side A favours (then `binds` is set and the term is constant in the parameters).
double clipped_term(double ratio, double a, double clip, bool& binds) {
  binds = (a > 0.0 && ratio > 1.0 + clip) || (a < 0.0 && ratio < 1.0 - clip);
  return binds ? std::clamp(ratio, 1.0 - clip, 1.0 + clip) * a : ratio * a;
}

agents::AdamConfig adam_config(const PpoConfig& c) {
  agents::AdamConfig a;
  a.learning_rate = c.learning_rate;
  a.max_grad_norm = c.max_grad_norm;
  return a;
}

}  // namespace

const sim::KeyTable<PpoConfig>& ppo_keys() {
  static const sim::KeyTable<PpoConfig> keys =
      sim::KeyTable<PpoConfig>()
          .real("ppo.clip", &PpoConfig::clip, 1e-6, 0.999, "", "epsilon of the clipped ratio (paper: 0.2)")
          .real("ppo.learning_rate", &PpoConfig::learning_rate, 1e-9, 1.0, "", "policy Adam step size (paper: 1e-4)")
          .integer("ppo.epochs", &PpoConfig::epochs, 1, 100000, "", "passes over an update's samples")
          .integer("ppo.minibatch", &PpoConfig::minibatch, 1, 100000000, "samples", "samples per gradient step")
          .real("ppo.entropy_coef", &PpoConfig::entropy_coef, 0.0, 1e3, "", "weight of the entropy bonus")
          .real("ppo.max_grad_norm", &PpoConfig::max_grad_norm, 0.0, 1e9, "",
                "the policy gradient's global norm is clipped to this (0: off)")
          .real("ppo.target_kl", &PpoConfig::target_kl, 0.0, 1e3, "nats",
                "an update's epochs stop once the mean KL exceeds 1.5 x this (0: off)");
  return keys;
}

PpoConfig load_ppo_config(sim::Config& cfg) {
  PpoConfig c;
  ppo_keys().read(cfg, c);
  return c;
}

double clipped_surrogate_value(const Eigen::Ref<const Eigen::VectorXd>& log_probs,
                               const Eigen::Ref<const Eigen::VectorXd>& old_log_probs,
                               const Eigen::Ref<const Eigen::VectorXd>& advantages, double clip) {
  const Eigen::Index n = log_probs.size();
  double surrogate = 0.0;
  bool binds = false;
  for (Eigen::Index i = 0; i < n; ++i)  // the sum of clipped_surrogate(), term for term
    surrogate += clipped_term(std::exp(log_probs(i) - old_log_probs(i)), advantages(i), clip, binds);
  return n > 0 ? surrogate / static_cast<double>(n) : 0.0;
}

double clipped_surrogate(const agents::GaussianPolicy& policy,
                         const Eigen::Ref<const Eigen::MatrixXd>& states,
                         const Eigen::Ref<const Eigen::MatrixXd>& actions,
                         const Eigen::Ref<const Eigen::VectorXd>& old_log_probs,
                         const Eigen::Ref<const Eigen::VectorXd>& advantages, double clip,
                         agents::PolicyWorkspace& ws, Eigen::VectorXd& weights,
                         Eigen::Ref<Eigen::VectorXd> grad, double& clip_fraction) {
  const Eigen::Index n = states.cols();
  const Eigen::VectorXd& log_probs = policy.log_prob(states, actions, ws);
  weights.resize(n);
  double surrogate = 0.0, clipped = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double ratio = std::exp(log_probs(i) - old_log_probs(i));
    const double a = advantages(i);
    bool clip_binds = false;
    surrogate += clipped_term(ratio, a, clip, clip_binds);
    // d(rho A) = rho A dlog pi: log_prob_gradient with weight rho A / n.
    weights(i) = clip_binds ? 0.0 : ratio * a / static_cast<double>(n);
    clipped += clip_binds ? 1.0 : 0.0;
  }
  policy.log_prob_gradient_after_log_prob(actions, weights, ws, grad);  // reuses log_prob's forward pass
  clip_fraction = n > 0 ? clipped / static_cast<double>(n) : 0.0;
  return n > 0 ? surrogate / static_cast<double>(n) : 0.0;
}

Ppo::Ppo(Eigen::Index param_count, const PpoConfig& config, std::unique_ptr<RiskMultiplier> multiplier,
         std::string name)
    : Ppo(param_count, config, RiskPenalty::single(std::move(multiplier)), std::move(name)) {}

Ppo::Ppo(Eigen::Index param_count, const PpoConfig& config, RiskPenalty penalty,
         std::string name)
    : config_(config),
      penalty_(std::move(penalty)),
      name_(std::move(name)),
      adam_(param_count, adam_config(config)) {
  ppo_keys().check(config);
}

UpdateDiagnostics Ppo::update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                              sim::Rng& rng) {
  // Pool the learners' samples in learner order, advantages standardized over the pool.
  samples_.gather(batches);
  const Eigen::Index total = samples_.size();
  if (total == 0) return UpdateDiagnostics{};
  samples_.standardize_advantages();
  penalty_.apply(samples_.risk_estimates, samples_.advantages, samples_.risk_advantages);
  const Eigen::Index obs_dim = policy.observation_dim(), act_dim = policy.action_dim();

  UpdateDiagnostics out;
  double kl = 0.0;  // the mean KL at the current parameters, whose forward pass pool_ws_ then holds
  grad_.resize(policy.param_count());
  order_.resize(static_cast<std::size_t>(total));
  const Eigen::Index mb = std::min(config_.minibatch, total);
  double clipped = 0.0, seen = 0.0;
  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    std::iota(order_.begin(), order_.end(), Eigen::Index{0});
    for (std::size_t k = order_.size(); k > 1; --k) {  // Fisher-Yates from the algorithm's stream
      const auto j = static_cast<std::size_t>(rng.next_u64() % k);
      std::swap(order_[k - 1], order_[j]);
    }
    for (Eigen::Index start = 0; start < total; start += mb) {
      const Eigen::Index n = std::min(mb, total - start);
      mb_states_.resize(obs_dim, n);
      mb_actions_.resize(act_dim, n);
      mb_old_log_probs_.resize(n);
      mb_advantages_.resize(n);
      for (Eigen::Index c = 0; c < n; ++c) {
        const Eigen::Index i = order_[static_cast<std::size_t>(start + c)];
        mb_states_.col(c) = samples_.states.col(i);
        mb_actions_.col(c) = samples_.actions.col(i);
        mb_old_log_probs_(c) = samples_.old_log_probs(i);
        mb_advantages_(c) = samples_.advantages(i);
      }
      double fraction = 0.0;
      grad_.setZero();
      clipped_surrogate(policy, mb_states_, mb_actions_, mb_old_log_probs_, mb_advantages_, config_.clip, ws_,
                        weights_, grad_, fraction);
      clipped += fraction * static_cast<double>(n);
      seen += static_cast<double>(n);
      if (config_.entropy_coef > 0.0) {
        entropy_grad_.setZero(policy.param_count());
        policy.entropy_gradient(mb_states_, ws_, entropy_grad_);
        grad_ += config_.entropy_coef * entropy_grad_;
      }
      grad_ = -grad_;  // Adam minimizes; the surrogate is maximized
      if (adam_.step(policy.params(), grad_)) ++out.gradient_steps;
    }
    if (config_.target_kl > 0.0) {
      kl = policy.mean_kl(samples_.states, samples_.old_mean, samples_.old_std, pool_ws_);
      if (kl > 1.5 * config_.target_kl) break;
    }
  }
  // The diagnostics at the final parameters share one forward pass over the pool: the last KL check's,
  // which follows every epoch's last step, or a new one without target_kl.
  if (config_.target_kl <= 0.0) kl = policy.mean_kl(samples_.states, samples_.old_mean, samples_.old_std, pool_ws_);
  out.kl = kl;
  out.entropy = policy.entropy_after_forward(pool_ws_).mean();
  const double surrogate = clipped_surrogate_value(policy.log_prob_after_forward(samples_.actions, pool_ws_),
                                                   samples_.old_log_probs, samples_.advantages, config_.clip);
  out.surrogate_before =
      samples_.advantages.mean();  // ratio 1 everywhere: the mean standardized advantage, ~0
  out.surrogate_after = surrogate;
  out.policy_changed = out.gradient_steps > 0;
  out.extra.emplace_back("clip_fraction", seen > 0.0 ? clipped / seen : 0.0);
  penalty_.append_diagnostics(out.extra);
  return out;
}

agents::NamedWords Ppo::resume_state() const {
  agents::NamedWords out;
  agents::StateWriter(out).adam("policy_adam", adam_);
  return out;
}

void Ppo::restore_resume_state(const agents::NamedWords& state) {
  agents::StateReader in(state);
  in.adam("policy_adam", adam_);
  in.expect_all_read();
}

}  // namespace kerb::algorithms
