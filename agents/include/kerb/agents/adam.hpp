// Adam (Kingma and Ba 2015, "Adam: A Method for Stochastic Optimization", Algorithm 1) on a flat
// parameter vector, with an optional clip of the gradient's global norm.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace kerb::agents {

/// Adam's settings (defaults: the paper's).
struct AdamConfig {
  double learning_rate = 1e-3;  ///< step size alpha (paper: 1e-3 for the critics, 1e-4 for PPO's policy)
  double beta1 = 0.9;           ///< decay of the first-moment estimate
  double beta2 = 0.999;         ///< decay of the second-moment estimate
  double epsilon = 1e-8;        ///< added to sqrt(second moment), in gradient units
  double max_grad_norm = 0.0;   ///< gradients with a larger Euclidean norm are scaled down to it; 0: no clip
};

/// Adam's state for one parameter vector: step count and both moment estimates.
class Adam {
 public:
  /// An optimizer for `size` parameters. Throws std::invalid_argument on settings out of range.
  explicit Adam(Eigen::Index size = 0, AdamConfig config = {});

  /// One update of params (size()) with gradient grad (size()) of the loss being MINIMIZED. A gradient
  /// with a non-finite entry is rejected: nothing changes and the call returns false.
  bool step(Eigen::Ref<Eigen::VectorXd> params, const Eigen::Ref<const Eigen::VectorXd>& grad);

  /// Forgets the moments and the step count.
  void reset();

  /// Number of parameters.
  Eigen::Index size() const { return m_.size(); }
  /// Settings.
  const AdamConfig& config() const { return config_; }
  /// Changes the learning rate (e.g. for a schedule); the moments are kept.
  void set_learning_rate(double learning_rate);
  /// Steps taken since construction or reset().
  std::int64_t step_count() const { return t_; }
  /// First-moment estimate m (biased, as in Algorithm 1).
  const Eigen::VectorXd& first_moment() const { return m_; }
  /// Second-moment estimate v (biased).
  const Eigen::VectorXd& second_moment() const { return v_; }
  /// Norm of the last accepted gradient before any clip (for logs).
  double last_grad_norm() const { return last_grad_norm_; }
  /// Continues from another optimizer's step count and moments (step_count(), first_moment(),
  /// second_moment()), e.g. from a checkpoint. Throws std::invalid_argument on a negative step count,
  /// moments of another size than size(), non-finite moments or a negative second moment.
  void restore(std::int64_t step_count, const Eigen::VectorXd& first_moment, const Eigen::VectorXd& second_moment);

 private:
  AdamConfig config_;
  Eigen::VectorXd m_, v_;
  std::int64_t t_ = 0;
  double last_grad_norm_ = 0.0;
};

}  // namespace kerb::agents
