// Behaviour cloning's supervised fit (see behaviour_cloning.hpp).
#include "kerb/algorithms/behaviour_cloning.hpp"

#include <algorithm>
#include <numeric>
#include <stdexcept>

namespace kerb::algorithms {

double fit_mean_action(agents::GaussianPolicy& policy, const Eigen::MatrixXd& states,
                       const Eigen::MatrixXd& targets, agents::Adam& adam, const CloneConfig& config,
                       sim::Rng& rng) {
  const Eigen::Index count = states.cols();
  if (states.rows() != policy.observation_dim() || targets.rows() != policy.action_dim() ||
      targets.cols() != count)
    throw std::invalid_argument("fit_mean_action: states must be obs_dim x N and targets act_dim x N");
  if (adam.size() != policy.param_count())
    throw std::invalid_argument("fit_mean_action: Adam sized for another network");
  if (config.epochs < 0 || config.minibatch < 1)
    throw std::invalid_argument("fit_mean_action: epochs >= 0 and minibatch >= 1");
  if (count == 0) return 0.0;
  const Eigen::Index mb = std::min(config.minibatch, count);
  std::vector<Eigen::Index> order(static_cast<std::size_t>(count));
  Eigen::MatrixXd batch_states(states.rows(), mb), batch_targets(targets.rows(), mb);
  Eigen::VectorXd grad(policy.param_count());
  agents::PolicyWorkspace ws;
  for (int epoch = 0; epoch < config.epochs; ++epoch) {
    std::iota(order.begin(), order.end(), Eigen::Index{0});
    for (std::size_t k = order.size(); k > 1; --k) {  // Fisher-Yates
      const auto j = static_cast<std::size_t>(rng.next_u64() % k);
      std::swap(order[k - 1], order[j]);
    }
    for (Eigen::Index start = 0; start < count; start += mb) {
      const Eigen::Index n = std::min(mb, count - start);
      for (Eigen::Index c = 0; c < n; ++c) {
        const Eigen::Index i = order[static_cast<std::size_t>(start + c)];
        batch_states.col(c) = states.col(i);
        batch_targets.col(c) = targets.col(i);
      }
      grad.setZero();
      policy.mean_regression_gradient(batch_states.leftCols(n), batch_targets.leftCols(n), ws, grad);
      adam.step(policy.params(), grad);
    }
  }
  grad.setZero();
  return policy.mean_regression_gradient(states, targets, ws, grad);
}

}  // namespace kerb::algorithms
