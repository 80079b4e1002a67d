// Behaviour cloning: the policy's mean action fitted to a controller's actions by supervised
// regression, and DAgger's aggregation of the states the fitted policy visits (Ross, Gordon, Bagnell
// 2011, "A Reduction of Imitation Learning and Structured Prediction to No-Regret Online Learning").
// A diagnostic that separates what the network can represent from what exploration and optimization
// find: a policy that cannot be fitted to a good controller cannot be learned either.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kerb/agents/adam.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::algorithms {

/// Settings of one supervised fit (config section [clone]).
struct CloneConfig {
  int epochs = 20;               ///< passes of Adam over the whole data set per fit
  Eigen::Index minibatch = 256;  ///< samples per Adam step
  double learning_rate = 1e-3;   ///< Adam's step size
};

/// Fits `policy`'s mean action to `targets` (act_dim x N, action units) at `states` (obs_dim x N) by
/// minimizing GaussianPolicy::mean_regression_gradient's loss with Adam over shuffled minibatches
/// (order from `rng`). Returns the loss over the whole set after the fit. Throws
/// std::invalid_argument on mismatched sizes or an Adam of another size.
double fit_mean_action(agents::GaussianPolicy& policy, const Eigen::MatrixXd& states,
                       const Eigen::MatrixXd& targets, agents::Adam& adam, const CloneConfig& config,
                       sim::Rng& rng);

}  // namespace kerb::algorithms
