// Running observation statistics (see normalizer.hpp).
#include "kerb/agents/normalizer.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace kerb::agents {

RunningNormalizer::RunningNormalizer(Eigen::Index dim, NormalizerConfig config) : config_(config) {
  if (dim < 0) throw std::invalid_argument("RunningNormalizer: negative dim");
  if (!std::isfinite(config_.clip) || !(config_.clip > 0.0)) {
    throw std::invalid_argument("RunningNormalizer: clip must be finite and > 0");
  }
  if (!std::isfinite(config_.epsilon) || !(config_.epsilon > 0.0)) {
    throw std::invalid_argument("RunningNormalizer: epsilon must be finite and > 0");
  }
  mean_.setZero(dim);
  m2_.setZero(dim);
}

template <typename Mean, typename M2>
void RunningNormalizer::merge_statistics(std::uint64_t count, const Mean& mean, const M2& m2) {
  if (count == 0) return;
  // Chan et al.: n = na + nb, delta = mean_b - mean_a, mean = mean_a + delta nb / n,
  // M2 = M2_a + M2_b + delta^2 na nb / n.
  const double na = static_cast<double>(count_), nb = static_cast<double>(count);
  const double n = na + nb;
  for (Eigen::Index k = 0; k < dim(); ++k) {
    const double delta = mean(k) - mean_(k);
    mean_(k) += delta * (nb / n);
    m2_(k) += m2(k) + delta * delta * (na * nb / n);
  }
  count_ += count;
}

void RunningNormalizer::update(const Eigen::Ref<const Eigen::MatrixXd>& batch) {
  if (batch.rows() != dim()) throw std::invalid_argument("RunningNormalizer::update: batch must be dim x B");
  if (frozen_ || batch.cols() == 0) return;
  // The batch's own (count, mean, M2) by two passes, then one merge: the same formula as merge().
  for (Eigen::Index i = 0; i < batch.cols(); ++i) {
    if (!batch.col(i).allFinite())
      throw std::invalid_argument("RunningNormalizer::update: non-finite sample");
  }
  const Eigen::VectorXd batch_mean = batch.rowwise().mean();
  const Eigen::VectorXd batch_m2 = (batch.colwise() - batch_mean).array().square().rowwise().sum();
  merge_statistics(static_cast<std::uint64_t>(batch.cols()), batch_mean, batch_m2);
}

void RunningNormalizer::merge(const RunningNormalizer& other) {
  if (other.dim() != dim()) throw std::invalid_argument("RunningNormalizer::merge: dimensions differ");
  if (frozen_) return;
  merge_statistics(other.count_, other.mean_, other.m2_);
}

Eigen::VectorXd RunningNormalizer::variance() const {
  if (count_ < 2) return Eigen::VectorXd::Ones(dim());
  return m2_ / static_cast<double>(count_);
}

void RunningNormalizer::normalize(const Eigen::Ref<const Eigen::MatrixXd>& x,
                                  Eigen::Ref<Eigen::MatrixXd> out) const {
  if (x.rows() != dim() || out.rows() != dim() || out.cols() != x.cols()) {
    throw std::invalid_argument("RunningNormalizer::normalize: x and out must both be dim x B");
  }
  const double inv_count = count_ < 2 ? 0.0 : 1.0 / static_cast<double>(count_);
  for (Eigen::Index k = 0; k < dim(); ++k) {
    const double var = count_ < 2 ? 1.0 : m2_(k) * inv_count;
    const double inv_sd = 1.0 / std::sqrt(var + config_.epsilon);
    for (Eigen::Index i = 0; i < x.cols(); ++i) {
      out(k, i) = std::clamp((x(k, i) - mean_(k)) * inv_sd, -config_.clip, config_.clip);
    }
  }
}

Eigen::MatrixXd RunningNormalizer::normalize(const Eigen::Ref<const Eigen::MatrixXd>& x) const {
  Eigen::MatrixXd out(x.rows(), x.cols());
  normalize(x, out);
  return out;
}

void RunningNormalizer::set_statistics(std::uint64_t count, const Eigen::VectorXd& mean,
                                       const Eigen::VectorXd& m2) {
  if (mean.size() != dim() || m2.size() != dim()) {
    throw std::invalid_argument("RunningNormalizer::set_statistics: mean and M2 must have dim entries");
  }
  if (!mean.allFinite() || !m2.allFinite() || (m2.array() < 0.0).any()) {
    throw std::invalid_argument("RunningNormalizer::set_statistics: mean and M2 must be finite, M2 >= 0");
  }
  count_ = count;
  mean_ = mean;
  m2_ = m2;
}

}  // namespace kerb::agents
