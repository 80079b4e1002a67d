// State critics and their regression fit (see critic.hpp).
#include "kerb/agents/critic.hpp"

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

namespace kerb::agents {
namespace {

std::vector<Eigen::Index> network_sizes(Eigen::Index state_dim, const CriticConfig& config) {
  if (state_dim < 1) throw std::invalid_argument("Critic: state size must be >= 1");
  std::vector<Eigen::Index> sizes{state_dim};
  sizes.insert(sizes.end(), config.hidden.begin(), config.hidden.end());
  sizes.push_back(1);
  return sizes;
}

}  // namespace

Critic::Critic(Eigen::Index state_dim, CriticConfig config)
    : config_(std::move(config)), net_(network_sizes(state_dim, config_), config_.precision) {}

void Critic::init(sim::Rng& rng) {
  net_.init(rng, config_.output_scale);
}

const Eigen::MatrixXd& Critic::predict(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                       MlpWorkspace& ws) const {
  return net_.forward(states, ws);
}

Eigen::VectorXd Critic::predict(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  MlpWorkspace ws;
  return predict(states, ws).row(0).transpose();
}

double Critic::loss(const Eigen::Ref<const Eigen::MatrixXd>& states,
                    const Eigen::Ref<const Eigen::VectorXd>& targets, MlpWorkspace& ws) const {
  if (targets.size() != states.cols()) throw std::invalid_argument("Critic::loss: one target per state");
  if (states.cols() == 0) return 0.0;
  return 0.5 * (predict(states, ws).row(0).transpose() - targets).squaredNorm() /
         static_cast<double>(states.cols());
}

double Critic::fit(const Eigen::Ref<const Eigen::MatrixXd>& states,
                   const Eigen::Ref<const Eigen::VectorXd>& targets, Adam& adam, int epochs,
                   Eigen::Index minibatch, sim::Rng& rng) {
  const Eigen::Index count = states.cols();
  if (states.rows() != state_dim() || targets.size() != count) {
    throw std::invalid_argument("Critic::fit: states must be state_dim x B with B targets");
  }
  if (epochs < 0 || minibatch < 1) throw std::invalid_argument("Critic::fit: epochs >= 0 and minibatch >= 1");
  if (adam.size() != param_count())
    throw std::invalid_argument("Critic::fit: Adam sized for another network");
  if (count == 0) return 0.0;
  minibatch = std::min(minibatch, count);
  order_.resize(static_cast<std::size_t>(count));
  batch_states_.resize(state_dim(), minibatch);
  batch_targets_.resize(minibatch);
  d_out_.resize(1, minibatch);
  grad_.resize(param_count());
  for (int epoch = 0; epoch < epochs; ++epoch) {
    // A fresh Fisher-Yates shuffle of 0..B-1 every pass (the same for a given rng state).
    std::iota(order_.begin(), order_.end(), Eigen::Index{0});
    for (std::size_t i = order_.size() - 1; i > 0; --i) {
      const auto j = std::min(static_cast<std::size_t>(rng.uniform() * static_cast<double>(i + 1)), i);
      std::swap(order_[i], order_[j]);
    }
    for (Eigen::Index start = 0; start < count; start += minibatch) {
      const Eigen::Index n = std::min(minibatch, count - start);
      for (Eigen::Index j = 0; j < n; ++j) {
        const Eigen::Index src = order_[static_cast<std::size_t>(start + j)];
        batch_states_.col(j) = states.col(src);
        batch_targets_(j) = targets(src);
      }
      MlpWorkspace& ws = n == minibatch ? ws_full_ : ws_tail_;
      const Eigen::MatrixXd& prediction = net_.forward(batch_states_.leftCols(n), ws);
      // d/dV_i of 0.5 mean (V - y)^2 = (V_i - y_i) / n.
      d_out_.leftCols(n) = (prediction.row(0) - batch_targets_.head(n).transpose()) / static_cast<double>(n);
      grad_.setZero();
      net_.backward(d_out_.leftCols(n), ws, grad_);
      adam.step(net_.params(), grad_);
    }
  }
  return loss(states, targets, ws_eval_);
}

}  // namespace kerb::agents
