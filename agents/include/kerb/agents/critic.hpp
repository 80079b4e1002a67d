// A state critic: an MLP from a state to one scalar, the value V(s) or the risk value V_risk(s) of
// the Actor-Critic-Risk architecture (docs/paper.md: state-value critics rather than the paper's
// Q(s, a), whose input layer the paper describes as the states alone), fitted by regression.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kerb/agents/adam.hpp"
#include "kerb/agents/mlp.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::agents {

/// Settings of a Critic's network.
struct CriticConfig {
  std::vector<Eigen::Index> hidden{100, 100};  ///< hidden layer widths (paper: 2 x 100 ELU)
  double output_scale = 1.0;                   ///< output-layer init gain (Mlp::init)
  Precision precision = Precision::kDouble;    ///< arithmetic of the network's passes
};

/// V(s): states (state_dim x B) -> one scalar per state (1 x B).
class Critic {
 public:
  /// A critic of state_dim-entry states; parameters zero until init(). Throws std::invalid_argument.
  explicit Critic(Eigen::Index state_dim, CriticConfig config = {});

  /// Initializes the network (Mlp::init with config().output_scale).
  void init(sim::Rng& rng);

  /// State size.
  Eigen::Index state_dim() const { return net_.in_dim(); }
  /// Settings.
  const CriticConfig& config() const { return config_; }
  /// The network.
  const Mlp& net() const { return net_; }
  /// Number of parameters.
  Eigen::Index param_count() const { return net_.param_count(); }
  /// Flat parameters (get and set).
  Eigen::VectorXd& params() { return net_.params(); }
  /// Flat parameters.
  const Eigen::VectorXd& params() const { return net_.params(); }

  /// Predictions for states (state_dim x B): 1 x B, a reference into ws. Allocation-free once ws is sized.
  const Eigen::MatrixXd& predict(const Eigen::Ref<const Eigen::MatrixXd>& states, MlpWorkspace& ws) const;
  /// Predictions for states, one per state (allocates: for tools and tests).
  Eigen::VectorXd predict(const Eigen::Ref<const Eigen::MatrixXd>& states) const;
  /// The regression loss 0.5 mean_i (V(s_i) - target_i)^2 on states and targets (B).
  double loss(const Eigen::Ref<const Eigen::MatrixXd>& states,
              const Eigen::Ref<const Eigen::VectorXd>& targets, MlpWorkspace& ws) const;

  /// Minimizes loss(states, targets) with `epochs` passes of Adam steps over minibatches of
  /// `minibatch` samples (the last one of a pass may be smaller), reshuffled every pass by a Fisher-Yates
  /// shuffle drawn from rng (so a seed fixes the fit). Returns the loss on all samples after the last
  /// step. Steps whose gradient is not finite are skipped (Adam::step). Throws std::invalid_argument on
  /// sizes or counts out of range.
  double fit(const Eigen::Ref<const Eigen::MatrixXd>& states,
             const Eigen::Ref<const Eigen::VectorXd>& targets, Adam& adam, int epochs, Eigen::Index minibatch,
             sim::Rng& rng);

 private:
  CriticConfig config_;
  Mlp net_;
  // fit()'s scratch, kept so that repeated fits of one batch size do not allocate.
  MlpWorkspace ws_full_, ws_tail_, ws_eval_;
  std::vector<Eigen::Index> order_;
  Eigen::MatrixXd batch_states_, d_out_;
  Eigen::VectorXd batch_targets_, grad_;
};

}  // namespace kerb::agents
