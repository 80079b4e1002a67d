// The paper's stochastic policy (Wen et al., Sec. II-C): an MLP whose outputs parameterize a diagonal
// Gaussian over actions, the mean through tanh scaled to the action bounds and the standard deviation
// through softplus. Everything the learners need from it: sampling, log-probabilities, entropy, KL,
// their exact parameter gradients and the exact Fisher-vector product (for CPO's natural gradient).
//
// Batches are column-major: states obs_dim x B, actions and distribution parameters act_dim x B.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "kerb/agents/mlp.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::agents {

/// Settings of a GaussianPolicy (its network and its initial distribution).
struct PolicyConfig {
  std::vector<Eigen::Index> hidden{100, 100};  ///< hidden layer widths (paper: 2 x 100 ELU)
  double init_std = 0.2;                       ///< std of every action entry at z_sigma = 0, action units
  double std_floor = 1e-3;                     ///< lower bound of the std, action units (< init_std)
  double output_scale = 0.01;  ///< output-layer init gain: the first policy is near (centre, init_std)
  Precision precision =
      Precision::kDouble;  ///< arithmetic of the network's passes (not saved in checkpoints)
  std::vector<double> clip_low{};   ///< the environment's lower action bounds when log-probabilities are of
                                  ///< the clipped actions (see GaussianPolicy); empty: of the unclipped
                                  ///< samples (not saved in checkpoints)
  std::vector<double> clip_high{};  ///< the environment's upper action bounds (with clip_low)
};

/// Scratch of a GaussianPolicy for one batch size (see MlpWorkspace); one per thread.
struct PolicyWorkspace {
  MlpWorkspace net;            ///< the network's workspace
  Eigen::MatrixXd mean;        ///< mean of the last forward(), act_dim x B
  Eigen::MatrixXd stddev;      ///< std of the last forward(), act_dim x B
  Eigen::MatrixXd dmean_dz;    ///< d mean / d z_mu = half_range (1 - tanh^2 z_mu), act_dim x B
  Eigen::MatrixXd dstd_dz;     ///< d std / d z_sigma = sigmoid(z_sigma + sigma_bias), act_dim x B
  Eigen::MatrixXd d_out;       ///< seed of the network's backward pass, 2 act_dim x B
  Eigen::MatrixXd actions;     ///< actions of the last sample(), act_dim x B
  Eigen::VectorXd per_sample;  ///< per-sample results (log-prob, entropy, KL), B
  Eigen::VectorXd scratch;     ///< param_count() scratch of the Fisher-vector product
  bool factored_fisher = true;  ///< fisher_vector_product_after_forward() through the network's Jacobian
                                ///< factors when they take at most kFisherFactorBytes (false: forward mode)
  Eigen::MatrixXd fisher_gram;            ///< fisher_solve_after_forward(): damping I + S J J^T S
  Eigen::LLT<Eigen::MatrixXd> fisher_llt;  ///< its Cholesky factor
  Eigen::VectorXd fisher_scale;           ///< S, the square roots of the Fisher's output weights
  Eigen::VectorXd fisher_rhs;             ///< a right-hand side through S J, then solved
  Eigen::MatrixXd fisher_seed;            ///< S times the solved side, 2 act_dim x B
};

/// The most memory a workspace's Jacobian factors may take (Mlp::jacobian_factor_bytes); larger batches
/// take the forward-mode Fisher-vector product.
inline constexpr std::size_t kFisherFactorBytes = std::size_t{64} << 20;

/// Diagonal Gaussian policy pi(a | s) = N(mean(s), diag(std(s)^2)) on a network with 2 act_dim
/// outputs z = (z_mu, z_sigma): mean = centre + half_range tanh(z_mu), std = floor + softplus(z_sigma
/// + sigma_bias), sigma_bias set so that std = init_std at z_sigma = 0. Log-probabilities are of the
/// unclipped samples (the environment clips actions to its bounds), or, with config.clip_low and
/// clip_high, of the actions the environment applies: a sample at or beyond a bound has the Gaussian's
/// mass beyond it, log Phi((low - mean) / std) or log Phi((mean - high) / std), and one inside its
/// density (the clipped action policy gradient, Fujita and Maeda 2018, Eq. 6). Entropy, KL and the
/// Fisher stay those of the unclipped Gaussian: its KL bounds the clipped actions' KL from above.
class GaussianPolicy {
 public:
  /// A policy for obs_dim observations and actions bounded by action_low < action_high (per entry,
  /// e.g. from sim::EnvSpec); parameters zero until init(). Throws std::invalid_argument on bad input.
  GaussianPolicy(Eigen::Index obs_dim, const std::vector<double>& action_low,
                 const std::vector<double>& action_high, PolicyConfig config = {});

  /// Initializes the network (Mlp::init with config().output_scale).
  void init(sim::Rng& rng);

  /// Observation size.
  Eigen::Index observation_dim() const { return net_.in_dim(); }
  /// Action size.
  Eigen::Index action_dim() const { return centre_.size(); }
  /// Lower action bounds.
  const Eigen::VectorXd& action_low() const { return low_; }
  /// Upper action bounds.
  const Eigen::VectorXd& action_high() const { return high_; }
  /// The settings it was built with.
  const PolicyConfig& config() const { return config_; }
  /// softplus^-1(init_std - std_floor), added to z_sigma.
  double sigma_bias() const { return sigma_bias_; }
  /// The network (outputs z_mu in rows 0..act_dim-1, z_sigma in rows act_dim..2 act_dim-1).
  const Mlp& net() const { return net_; }
  /// Number of parameters.
  Eigen::Index param_count() const { return net_.param_count(); }
  /// Changes the arithmetic of the network's passes (config().precision follows).
  void set_precision(Precision p) {
    net_.set_precision(p);
    config_.precision = p;
  }
  /// Flat parameters (get and set, e.g. for CPO's line search).
  Eigen::VectorXd& params() { return net_.params(); }
  /// Flat parameters.
  const Eigen::VectorXd& params() const { return net_.params(); }

  /// Distribution parameters for states (obs_dim x B): fills ws.mean, ws.stddev (act_dim x B) and
  /// their derivatives with respect to the network outputs.
  void forward(const Eigen::Ref<const Eigen::MatrixXd>& states, PolicyWorkspace& ws) const;

  /// Per-sample log pi(a_i | s_i) (B; sum over action entries) of actions (act_dim x B).
  const Eigen::VectorXd& log_prob(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                  const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                  PolicyWorkspace& ws) const;
  /// Per-sample entropy (B), nats.
  const Eigen::VectorXd& entropy(const Eigen::Ref<const Eigen::MatrixXd>& states, PolicyWorkspace& ws) const;
  /// log_prob() and entropy() for the states of the forward() (or mean_kl(), log_prob(), entropy()) call
  /// ws holds, without a new forward pass; the results overwrite ws.per_sample. Parameters unchanged since.
  const Eigen::VectorXd& log_prob_after_forward(const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                                PolicyWorkspace& ws) const;
  /// See log_prob_after_forward().
  const Eigen::VectorXd& entropy_after_forward(PolicyWorkspace& ws) const;
  /// KL(old || new) of diagonal Gaussians given by their means and stds (act_dim x B each): writes the
  /// per-sample KL into per_sample (B) and returns its mean.
  static double kl(const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                   const Eigen::Ref<const Eigen::MatrixXd>& old_std,
                   const Eigen::Ref<const Eigen::MatrixXd>& new_mean,
                   const Eigen::Ref<const Eigen::MatrixXd>& new_std, Eigen::VectorXd& per_sample);
  /// Mean over states of KL(old || this policy); per-sample values left in ws.per_sample.
  double mean_kl(const Eigen::Ref<const Eigen::MatrixXd>& states,
                 const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                 const Eigen::Ref<const Eigen::MatrixXd>& old_std, PolicyWorkspace& ws) const;

  /// Samples a_i = mean(s_i) + std(s_i) * N(0, 1) (unclipped) for each column, entries in order;
  /// returns the actions (act_dim x B, a reference to ws.actions).
  const Eigen::MatrixXd& sample(const Eigen::Ref<const Eigen::MatrixXd>& states, sim::Rng& rng,
                                PolicyWorkspace& ws) const;
  /// The deterministic action (the mean) per column (act_dim x B, a reference to ws.mean).
  const Eigen::MatrixXd& mean_action(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                     PolicyWorkspace& ws) const;
  /// One sampled action for one state (allocates a workspace: for tools and tests, not rollouts).
  Eigen::VectorXd sample(const Eigen::VectorXd& state, sim::Rng& rng) const;
  /// The mean action for one state (allocates a workspace: for tools and tests, not rollouts).
  Eigen::VectorXd mean_action(const Eigen::VectorXd& state) const;

  /// ADDS d/dparams of sum_i w_i log pi(a_i | s_i) into grad (param_count()); weights B. Returns that sum.
  /// (PPO's and CPO's surrogates: w_i = ratio_i A_i / B where not clipped, and so on.)
  double log_prob_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                           const Eigen::Ref<const Eigen::MatrixXd>& actions,
                           const Eigen::Ref<const Eigen::VectorXd>& weights, PolicyWorkspace& ws,
                           Eigen::Ref<Eigen::VectorXd> grad) const;
  /// log_prob_gradient() for the states of the log_prob(states, actions, ws) call just made, reusing
  /// its forward pass (ws must not have been used since). Returns sum_i w_i log pi(a_i | s_i).
  double log_prob_gradient_after_log_prob(const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                          const Eigen::Ref<const Eigen::VectorXd>& weights,
                                          PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const;
  /// ADDS d/dparams of the mean KL(old || this policy) into grad. Returns the mean KL.
  double kl_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                     const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                     const Eigen::Ref<const Eigen::MatrixXd>& old_std, PolicyWorkspace& ws,
                     Eigen::Ref<Eigen::VectorXd> grad) const;
  /// ADDS d/dparams of the behaviour-cloning loss L = 1/(2B) sum_i sum_k ((mean_k(s_i) - target_k,i) /
  /// half_range_k)^2 into grad: the squared error of the mean action against target actions (act_dim x
  /// B, in action units), each entry measured in units of its half range. Returns L. The std is not
  /// part of the loss (its parameters get no gradient).
  double mean_regression_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                  const Eigen::Ref<const Eigen::MatrixXd>& targets, PolicyWorkspace& ws,
                                  Eigen::Ref<Eigen::VectorXd> grad) const;
  /// ADDS d/dparams of the mean entropy into grad. Returns the mean entropy, nats.
  double entropy_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states, PolicyWorkspace& ws,
                          Eigen::Ref<Eigen::VectorXd> grad) const;

  /// Writes (F + damping I) v into out (both param_count()), F the exact Fisher information of the
  /// policy averaged over states: F = mean_s J_s^T M_s J_s, J_s the Jacobian of (mean, std) with respect
  /// to the parameters and M_s = diag(1/std^2, 2/std^2). It is also the Hessian of the mean KL(old ||
  /// new) at new = old. A forward pass, then one forward-mode and one reverse pass, no matrix: F v =
  /// mean_s J_s^T (M_s (J_s v)).
  void fisher_vector_product(const Eigen::Ref<const Eigen::MatrixXd>& states,
                             const Eigen::Ref<const Eigen::VectorXd>& v, double damping, PolicyWorkspace& ws,
                             Eigen::Ref<Eigen::VectorXd> out) const;
  /// fisher_vector_product() for the states of the forward() call ws holds (forward(states, ws) once,
  /// then many products, as conjugate gradient does): skips the forward pass. Parameters unchanged since.
  /// Through the network's Jacobian factors (Mlp::jacobian_product, built by the first product after a
  /// forward) when ws.factored_fisher and they fit kFisherFactorBytes: no tangent or delta then crosses
  /// a hidden-to-hidden layer, two of a product's four matrix products per such layer (1.5 to 1.7 x
  /// faster on a 2 x 100 net, bench BM_PolicyFisherProductAfterForward). The same F v to rounding.
  void fisher_vector_product_after_forward(const Eigen::Ref<const Eigen::VectorXd>& v, double damping,
                                           PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> out) const;
  /// Solves (F + damping I) x = rhs exactly, for each column of rhs (param_count() x r), F the Fisher
  /// of the forward pass ws holds, damping > 0. With F = J^T S^2 J (J the Jacobian of the network's
  /// 2 act_dim outputs over the B samples, S^2 the weights fisher_vector_product() applies), the
  /// Woodbury identity gives x = (rhs - J^T S (damping I + S J J^T S)^{-1} S J rhs) / damping: the
  /// samples' Gram matrix J J^T (Mlp::jacobian_gram, 2 act_dim B square), one Cholesky factorization,
  /// then one Jacobian and one transpose product per column, where conjugate gradient takes one
  /// Fisher product per iteration. Returns false if the factorization fails or x is not finite.
  /// Throws std::invalid_argument on sizes or a damping that is not > 0.
  bool fisher_solve_after_forward(const Eigen::Ref<const Eigen::MatrixXd>& rhs, double damping,
                                  PolicyWorkspace& ws, Eigen::Ref<Eigen::MatrixXd> x) const;

 private:
  // Sizes ws's own buffers for batch B.
  void prepare(PolicyWorkspace& ws, Eigen::Index batch) const;
  // Mean, std and their derivatives from the network outputs already in ws.net.
  void distribution_from_outputs(PolicyWorkspace& ws) const;
  // (F + damping I) v on the forward pass ws holds, through the Jacobian factors or by forward mode.
  void fisher_product(const Eigen::Ref<const Eigen::VectorXd>& v, double damping, PolicyWorkspace& ws,
                      Eigen::Ref<Eigen::VectorXd> out, bool factored) const;
  // Turns d_mean, d_std in ws.d_out's two halves into dL/dz_mu, dL/dz_sigma (the output transforms' D).
  void chain_to_outputs(PolicyWorkspace& ws) const;
  // Backward pass with d_mean, d_std (dL/dmean, dL/dstd) already in ws.d_out's two halves.
  void backward_from_distribution(PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const;

  PolicyConfig config_;
  Mlp net_;
  Eigen::VectorXd low_, high_, centre_, half_range_;
  double sigma_bias_ = 0.0;
};

}  // namespace kerb::agents
