// The Gaussian policy's distribution, its statistics and their exact gradients (see policy.hpp).
#include "kerb/agents/policy.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace kerb::agents {
namespace {

using Eigen::Index;

constexpr double kHalfLogTwoPi = 0.91893853320467274178;  // 0.5 log(2 pi)

// softplus(y) = log(1 + e^y), in a form that neither overflows nor loses small values.
double softplus(double y) {
  return std::max(y, 0.0) + std::log1p(std::exp(-std::abs(y)));
}

// softplus^-1(x) = log(e^x - 1) = x + log(1 - e^-x), for x > 0.
double inverse_softplus(double x) {
  return x + std::log(-std::expm1(-x));
}

// d softplus / dy = sigmoid(y).
double sigmoid(double y) {
  return 1.0 / (1.0 + std::exp(-y));
}

bool finite(double x) {
  return std::isfinite(x);
}

constexpr double kInvSqrtTwo = 0.70710678118654752440;  // 1 / sqrt(2)

// log Phi(x) of the standard normal CDF and the inverse Mills ratio phi(x) / Phi(x) = d log Phi / dx.
// erfc keeps Phi's relative precision in the lower tail down to x = -30; below, the asymptotic series
// Phi(x) = phi(x) / -x (1 - 1/x^2 + 3/x^4 - ...) (Abramowitz and Stegun 26.2.12), whose next term is
// 15 / x^6 < 2e-8 there.
struct LogCdf {
  double value;  ///< log Phi(x)
  double slope;  ///< phi(x) / Phi(x)
};
LogCdf log_normal_cdf(double x) {
  if (x > -30.0) {
    const double cdf = 0.5 * std::erfc(-x * kInvSqrtTwo);
    const double pdf = std::exp(-0.5 * x * x - kHalfLogTwoPi);
    return {std::log(cdf), pdf / cdf};
  }
  const double r = 1.0 / (x * x), series = 1.0 - r + 3.0 * r * r;
  return {-0.5 * x * x - kHalfLogTwoPi - std::log(-x) + std::log(series), -x / series};
}

// Means over the batch need at least one sample.
void require_samples(Index batch, const char* where) {
  if (batch < 1) throw std::invalid_argument(std::string("GaussianPolicy::") + where + ": empty batch");
}

std::vector<Index> network_sizes(Index obs_dim, const PolicyConfig& config, std::size_t act_dim) {
  std::vector<Index> sizes{obs_dim};
  sizes.insert(sizes.end(), config.hidden.begin(), config.hidden.end());
  sizes.push_back(2 * static_cast<Index>(act_dim));
  return sizes;
}

// Returns config once the constructor's arguments are checked; throws std::invalid_argument otherwise.
PolicyConfig validated(Index obs_dim, const std::vector<double>& low, const std::vector<double>& high,
                       PolicyConfig config) {
  auto fail = [](const std::string& why) { throw std::invalid_argument("GaussianPolicy: " + why); };
  if (obs_dim < 1) fail("observation size must be >= 1");
  if (low.empty() || low.size() != high.size()) {
    fail("action bounds must be two non-empty vectors of one size");
  }
  for (std::size_t k = 0; k < low.size(); ++k) {
    if (!finite(low[k]) || !finite(high[k]) || !(low[k] < high[k])) {
      fail("action bound " + std::to_string(k) + " must be finite with low < high");
    }
  }
  if (!finite(config.std_floor) || !(config.std_floor > 0.0)) fail("std_floor must be finite and > 0");
  if (!finite(config.init_std) || !(config.init_std > config.std_floor)) {
    fail("init_std must be finite and > std_floor");
  }
  if (!finite(config.output_scale)) fail("output_scale must be finite");
  if (!config.clip_low.empty() || !config.clip_high.empty()) {
    if (config.clip_low.size() != low.size() || config.clip_high.size() != low.size())
      fail("clip bounds must be empty or one per action entry");
    for (std::size_t k = 0; k < low.size(); ++k) {
      if (!finite(config.clip_low[k]) || !finite(config.clip_high[k]) ||
          !(config.clip_low[k] < config.clip_high[k]))
        fail("clip bound " + std::to_string(k) + " must be finite with low < high");
    }
  }
  return config;
}

}  // namespace

GaussianPolicy::GaussianPolicy(Index obs_dim, const std::vector<double>& action_low,
                               const std::vector<double>& action_high, PolicyConfig config)
    : config_(validated(obs_dim, action_low, action_high, std::move(config))),
      net_(network_sizes(obs_dim, config_, action_low.size()), config_.precision),
      low_(Eigen::Map<const Eigen::VectorXd>(action_low.data(), static_cast<Index>(action_low.size()))),
      high_(Eigen::Map<const Eigen::VectorXd>(action_high.data(), static_cast<Index>(action_high.size()))),
      centre_(0.5 * (low_ + high_)),
      half_range_(0.5 * (high_ - low_)),
      sigma_bias_(inverse_softplus(config_.init_std - config_.std_floor)) {}

void GaussianPolicy::init(sim::Rng& rng) {
  net_.init(rng, config_.output_scale);
}

void GaussianPolicy::prepare(PolicyWorkspace& ws, Index batch) const {
  const Index a = action_dim();
  ws.mean.resize(a, batch);  // each resize is a no-op when the size is unchanged
  ws.stddev.resize(a, batch);
  ws.dmean_dz.resize(a, batch);
  ws.dstd_dz.resize(a, batch);
  ws.d_out.resize(2 * a, batch);
  ws.actions.resize(a, batch);
  ws.per_sample.resize(batch);
}

void GaussianPolicy::distribution_from_outputs(PolicyWorkspace& ws) const {
  const Eigen::MatrixXd& z = ws.net.output();
  const Index a = action_dim(), batch = z.cols();
  prepare(ws, batch);
  for (Index i = 0; i < batch; ++i) {
    for (Index k = 0; k < a; ++k) {
      const double t = std::tanh(z(k, i));
      ws.mean(k, i) = centre_(k) + half_range_(k) * t;
      ws.dmean_dz(k, i) = half_range_(k) * (1.0 - t * t);
      const double y = z(a + k, i) + sigma_bias_;
      ws.stddev(k, i) = config_.std_floor + softplus(y);
      ws.dstd_dz(k, i) = sigmoid(y);
    }
  }
}

void GaussianPolicy::chain_to_outputs(PolicyWorkspace& ws) const {
  // Chain rule through the output transforms: dL/dz_mu = dL/dmean dmean/dz_mu, likewise for sigma.
  const Index a = action_dim();
  ws.d_out.topRows(a).array() *= ws.dmean_dz.array();
  ws.d_out.bottomRows(a).array() *= ws.dstd_dz.array();
}

void GaussianPolicy::backward_from_distribution(PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const {
  chain_to_outputs(ws);
  net_.backward(ws.d_out, ws.net, grad);
}

void GaussianPolicy::forward(const Eigen::Ref<const Eigen::MatrixXd>& states, PolicyWorkspace& ws) const {
  net_.forward(states, ws.net);
  distribution_from_outputs(ws);
}

const Eigen::VectorXd& GaussianPolicy::log_prob(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                                const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                                PolicyWorkspace& ws) const {
  if (actions.rows() != action_dim() || actions.cols() != states.cols()) {
    throw std::invalid_argument("GaussianPolicy::log_prob: actions must be act_dim x B");
  }
  forward(states, ws);
  return log_prob_after_forward(actions, ws);
}

const Eigen::VectorXd& GaussianPolicy::log_prob_after_forward(const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                                              PolicyWorkspace& ws) const {
  const Index batch = ws.mean.cols();
  if (actions.rows() != action_dim() || actions.cols() != batch || ws.mean.rows() != action_dim()) {
    throw std::invalid_argument("GaussianPolicy::log_prob_after_forward: actions must be act_dim x B of the last forward()");
  }
  // log N(a; m, s^2) = -0.5 ((a - m) / s)^2 - log s - 0.5 log(2 pi), summed over the entries; with
  // clip bounds, log Phi((low - m) / s) at or below low and log Phi((m - high) / s) at or above high.
  const bool clipped = !config_.clip_low.empty();
  for (Index i = 0; i < batch; ++i) {
    double sum = 0.0;
    for (Index k = 0; k < action_dim(); ++k) {
      const double a = actions(k, i), m = ws.mean(k, i), s = ws.stddev(k, i);
      const auto kk = static_cast<std::size_t>(k);
      if (clipped && a <= config_.clip_low[kk]) {
        sum += log_normal_cdf((config_.clip_low[kk] - m) / s).value;
      } else if (clipped && a >= config_.clip_high[kk]) {
        sum += log_normal_cdf((m - config_.clip_high[kk]) / s).value;
      } else {
        const double u = (a - m) / s;
        sum += -0.5 * u * u - std::log(s) - kHalfLogTwoPi;
      }
    }
    ws.per_sample(i) = sum;
  }
  return ws.per_sample;
}

const Eigen::VectorXd& GaussianPolicy::entropy(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                               PolicyWorkspace& ws) const {
  forward(states, ws);
  return entropy_after_forward(ws);
}

const Eigen::VectorXd& GaussianPolicy::entropy_after_forward(PolicyWorkspace& ws) const {
  // H(N(m, s^2)) = log s + 0.5 (1 + log(2 pi)) per entry.
  for (Index i = 0; i < ws.stddev.cols(); ++i) {
    double sum = 0.0;
    for (Index k = 0; k < action_dim(); ++k) sum += std::log(ws.stddev(k, i)) + 0.5 + kHalfLogTwoPi;
    ws.per_sample(i) = sum;
  }
  return ws.per_sample;
}

double GaussianPolicy::kl(const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                          const Eigen::Ref<const Eigen::MatrixXd>& old_std,
                          const Eigen::Ref<const Eigen::MatrixXd>& new_mean,
                          const Eigen::Ref<const Eigen::MatrixXd>& new_std, Eigen::VectorXd& per_sample) {
  const Index a = old_mean.rows(), batch = old_mean.cols();
  if (old_std.rows() != a || new_mean.rows() != a || new_std.rows() != a || old_std.cols() != batch ||
      new_mean.cols() != batch || new_std.cols() != batch) {
    throw std::invalid_argument("GaussianPolicy::kl: means and stds must all be act_dim x B");
  }
  per_sample.resize(batch);
  // KL(N(m0, s0^2) || N(m1, s1^2)) = log(s1 / s0) + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2 per entry.
  for (Index i = 0; i < batch; ++i) {
    double sum = 0.0;
    for (Index k = 0; k < a; ++k) {
      const double s0 = old_std(k, i), s1 = new_std(k, i), dm = old_mean(k, i) - new_mean(k, i);
      sum += std::log(s1 / s0) + (s0 * s0 + dm * dm) / (2.0 * s1 * s1) - 0.5;
    }
    per_sample(i) = sum;
  }
  return batch > 0 ? per_sample.mean() : 0.0;
}

double GaussianPolicy::mean_kl(const Eigen::Ref<const Eigen::MatrixXd>& states,
                               const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                               const Eigen::Ref<const Eigen::MatrixXd>& old_std, PolicyWorkspace& ws) const {
  forward(states, ws);
  return kl(old_mean, old_std, ws.mean, ws.stddev, ws.per_sample);
}

const Eigen::MatrixXd& GaussianPolicy::sample(const Eigen::Ref<const Eigen::MatrixXd>& states, sim::Rng& rng,
                                              PolicyWorkspace& ws) const {
  forward(states, ws);
  for (Index i = 0; i < states.cols(); ++i) {
    for (Index k = 0; k < action_dim(); ++k)
      ws.actions(k, i) = ws.mean(k, i) + ws.stddev(k, i) * rng.normal();
  }
  return ws.actions;
}

const Eigen::MatrixXd& GaussianPolicy::mean_action(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                                   PolicyWorkspace& ws) const {
  forward(states, ws);
  return ws.mean;
}

Eigen::VectorXd GaussianPolicy::sample(const Eigen::VectorXd& state, sim::Rng& rng) const {
  PolicyWorkspace ws;
  return sample(state, rng, ws).col(0);
}

Eigen::VectorXd GaussianPolicy::mean_action(const Eigen::VectorXd& state) const {
  PolicyWorkspace ws;
  return mean_action(state, ws).col(0);
}

double GaussianPolicy::log_prob_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                         const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                         const Eigen::Ref<const Eigen::VectorXd>& weights,
                                         PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const {
  if (weights.size() != states.cols())
    throw std::invalid_argument("GaussianPolicy::log_prob_gradient: B weights");
  log_prob(states, actions, ws);
  return log_prob_gradient_after_log_prob(actions, weights, ws, grad);
}

double GaussianPolicy::log_prob_gradient_after_log_prob(const Eigen::Ref<const Eigen::MatrixXd>& actions,
                                                        const Eigen::Ref<const Eigen::VectorXd>& weights,
                                                        PolicyWorkspace& ws,
                                                        Eigen::Ref<Eigen::VectorXd> grad) const {
  if (weights.size() != ws.mean.cols() || actions.cols() != ws.mean.cols() ||
      ws.per_sample.size() != ws.mean.cols())
    throw std::invalid_argument("GaussianPolicy::log_prob_gradient_after_log_prob: B weights and actions");
  const double objective = ws.per_sample.dot(weights);
  // d log N / dm = (a - m) / s^2, d log N / ds = (a - m)^2 / s^3 - 1 / s. A clipped entry's
  // log Phi(x), x = (low - m) / s or (m - high) / s, has d/dm = -+lambda(x) / s and d/ds = -lambda(x) x / s
  // with lambda = phi / Phi.
  const Index a = action_dim();
  const bool clipped = !config_.clip_low.empty();
  for (Index i = 0; i < actions.cols(); ++i) {
    for (Index k = 0; k < a; ++k) {
      const double s = ws.stddev(k, i), m = ws.mean(k, i), act = actions(k, i);
      const auto kk = static_cast<std::size_t>(k);
      if (clipped && (act <= config_.clip_low[kk] || act >= config_.clip_high[kk])) {
        const bool below = act <= config_.clip_low[kk];
        const double x = below ? (config_.clip_low[kk] - m) / s : (m - config_.clip_high[kk]) / s;
        const double lambda = log_normal_cdf(x).slope;
        ws.d_out(k, i) = weights(i) * (below ? -lambda : lambda) / s;
        ws.d_out(a + k, i) = weights(i) * (-lambda * x / s);
        continue;
      }
      const double diff = act - m;
      ws.d_out(k, i) = weights(i) * diff / (s * s);
      ws.d_out(a + k, i) = weights(i) * (diff * diff / (s * s * s) - 1.0 / s);
    }
  }
  backward_from_distribution(ws, grad);
  return objective;
}

double GaussianPolicy::kl_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                   const Eigen::Ref<const Eigen::MatrixXd>& old_mean,
                                   const Eigen::Ref<const Eigen::MatrixXd>& old_std, PolicyWorkspace& ws,
                                   Eigen::Ref<Eigen::VectorXd> grad) const {
  require_samples(states.cols(), "kl_gradient");
  const double mean = mean_kl(states, old_mean, old_std, ws);
  // With respect to the new (m1, s1): dKL/dm1 = (m1 - m0) / s1^2, dKL/ds1 = 1/s1 - (s0^2 + (m0 - m1)^2) /
  // s1^3.
  const Index a = action_dim(), batch = states.cols();
  const double inv_batch = 1.0 / static_cast<double>(batch);
  for (Index i = 0; i < batch; ++i) {
    for (Index k = 0; k < a; ++k) {
      const double s0 = old_std(k, i), s1 = ws.stddev(k, i), dm = ws.mean(k, i) - old_mean(k, i);
      ws.d_out(k, i) = inv_batch * dm / (s1 * s1);
      ws.d_out(a + k, i) = inv_batch * (1.0 / s1 - (s0 * s0 + dm * dm) / (s1 * s1 * s1));
    }
  }
  backward_from_distribution(ws, grad);
  return mean;
}

double GaussianPolicy::mean_regression_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                                const Eigen::Ref<const Eigen::MatrixXd>& targets,
                                                PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const {
  require_samples(states.cols(), "mean_regression_gradient");
  if (targets.rows() != action_dim() || targets.cols() != states.cols())
    throw std::invalid_argument("GaussianPolicy::mean_regression_gradient: targets must be act_dim x B");
  forward(states, ws);
  // dL/dmean_k = (mean_k - target_k) / (B half_range_k^2); dL/dstd = 0.
  const Index a = action_dim(), batch = states.cols();
  const double inv_batch = 1.0 / static_cast<double>(batch);
  double loss = 0.0;
  for (Index i = 0; i < batch; ++i) {
    for (Index k = 0; k < a; ++k) {
      const double inv_range_sq = 1.0 / (half_range_(k) * half_range_(k));
      const double err = ws.mean(k, i) - targets(k, i);
      loss += 0.5 * inv_batch * inv_range_sq * err * err;
      ws.d_out(k, i) = inv_batch * inv_range_sq * err;
      ws.d_out(a + k, i) = 0.0;
    }
  }
  backward_from_distribution(ws, grad);
  return loss;
}

double GaussianPolicy::entropy_gradient(const Eigen::Ref<const Eigen::MatrixXd>& states, PolicyWorkspace& ws,
                                        Eigen::Ref<Eigen::VectorXd> grad) const {
  require_samples(states.cols(), "entropy_gradient");
  const double mean = entropy(states, ws).mean();
  // dH/dm = 0, dH/ds = 1/s per entry.
  const Index a = action_dim(), batch = states.cols();
  const double inv_batch = 1.0 / static_cast<double>(batch);
  ws.d_out.topRows(a).setZero();
  ws.d_out.bottomRows(a).array() = inv_batch / ws.stddev.array();
  backward_from_distribution(ws, grad);
  return mean;
}

void GaussianPolicy::fisher_vector_product(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                           const Eigen::Ref<const Eigen::VectorXd>& v, double damping,
                                           PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> out) const {
  require_samples(states.cols(), "fisher_vector_product");
  if (out.size() != param_count())
    throw std::invalid_argument("GaussianPolicy::fisher_vector_product: out size");
  forward(states, ws);
  fisher_product(v, damping, ws, out, false);  // one product: forward mode (the factors pay over many)
}

void GaussianPolicy::fisher_vector_product_after_forward(const Eigen::Ref<const Eigen::VectorXd>& v,
                                                         double damping, PolicyWorkspace& ws,
                                                         Eigen::Ref<Eigen::VectorXd> out) const {
  fisher_product(v, damping, ws, out,
                 ws.factored_fisher && net_.jacobian_factor_bytes(ws.net.batch_size()) <= kFisherFactorBytes);
}

void GaussianPolicy::fisher_product(const Eigen::Ref<const Eigen::VectorXd>& v, double damping,
                                    PolicyWorkspace& ws, Eigen::Ref<Eigen::VectorXd> out, bool factored) const {
  if (out.size() != param_count() || v.size() != param_count())
    throw std::invalid_argument(
        "GaussianPolicy::fisher_vector_product: v and out must have param_count() entries");
  // J_z v (z the network outputs) on the forward pass ws holds (mean, std, D): through the Jacobian
  // factors, or by forward mode.
  const Eigen::MatrixXd& jz_v = factored ? net_.jacobian_product(v, ws.net) : net_.jvp_after_forward(v, ws.net);
  // J v = D J_z v with D = diag(dmean/dz_mu, dstd/dz_sigma); then M (J v) / B, and J^T of that is
  // J_z^T (D M D J_z v) / B: one reverse pass with seed D M D J_z v / B (backward_from_distribution
  // applies the last D).
  const Index a = action_dim(), batch = jz_v.cols();
  const double inv_batch = 1.0 / static_cast<double>(batch);
  for (Index i = 0; i < batch; ++i) {
    for (Index k = 0; k < a; ++k) {
      const double inv_var = 1.0 / (ws.stddev(k, i) * ws.stddev(k, i));
      ws.d_out(k, i) = inv_batch * inv_var * ws.dmean_dz(k, i) * jz_v(k, i);
      ws.d_out(a + k, i) = inv_batch * 2.0 * inv_var * ws.dstd_dz(k, i) * jz_v(a + k, i);
    }
  }
  ws.scratch.setZero(param_count());
  if (factored) {
    chain_to_outputs(ws);
    net_.jacobian_transpose_product(ws.d_out, ws.net, ws.scratch);
  } else {
    backward_from_distribution(ws, ws.scratch);
  }
  out = ws.scratch + damping * v;  // elementwise, so out may be v itself
}

bool GaussianPolicy::fisher_solve_after_forward(const Eigen::Ref<const Eigen::MatrixXd>& rhs, double damping,
                                                PolicyWorkspace& ws, Eigen::Ref<Eigen::MatrixXd> x) const {
  if (!(damping > 0.0) || !std::isfinite(damping))
    throw std::invalid_argument("GaussianPolicy::fisher_solve_after_forward: damping must be > 0, got " +
                                std::to_string(damping));
  if (rhs.rows() != param_count() || x.rows() != param_count() || x.cols() != rhs.cols())
    throw std::invalid_argument(
        "GaussianPolicy::fisher_solve_after_forward: rhs and x must be param_count() x r alike");
  const Index a = action_dim(), batch = ws.stddev.cols(), m = 2 * a * batch;
  // S in the Gram's order (output k of sample i at k B + i): the square roots of fisher_product()'s
  // weights, (1/B) dmean_dz^2 / std^2 for the mean's outputs and (2/B) dstd_dz^2 / std^2 for the std's.
  ws.fisher_scale.resize(m);
  const double inv_batch = 1.0 / static_cast<double>(batch);
  for (Index i = 0; i < batch; ++i) {
    for (Index k = 0; k < a; ++k) {
      const double inv_std = 1.0 / ws.stddev(k, i);
      ws.fisher_scale(k * batch + i) = std::sqrt(inv_batch) * inv_std * std::abs(ws.dmean_dz(k, i));
      ws.fisher_scale((a + k) * batch + i) = std::sqrt(2.0 * inv_batch) * inv_std * std::abs(ws.dstd_dz(k, i));
    }
  }
  net_.jacobian_gram(ws.net, ws.fisher_gram);
  ws.fisher_gram.array().colwise() *= ws.fisher_scale.array();
  ws.fisher_gram.array().rowwise() *= ws.fisher_scale.transpose().array();
  ws.fisher_gram.diagonal().array() += damping;
  ws.fisher_llt.compute(ws.fisher_gram);
  if (ws.fisher_llt.info() != Eigen::Success) return false;
  ws.fisher_rhs.resize(m);
  ws.fisher_seed.resize(2 * a, batch);
  for (Index c = 0; c < rhs.cols(); ++c) {
    const Eigen::MatrixXd& jz = net_.jacobian_product(rhs.col(c), ws.net);  // J rhs, 2 act_dim x B
    for (Index k = 0; k < 2 * a; ++k)
      for (Index i = 0; i < batch; ++i) ws.fisher_rhs(k * batch + i) = ws.fisher_scale(k * batch + i) * jz(k, i);
    ws.fisher_llt.solveInPlace(ws.fisher_rhs);
    for (Index k = 0; k < 2 * a; ++k)
      for (Index i = 0; i < batch; ++i) ws.fisher_seed(k, i) = ws.fisher_scale(k * batch + i) * ws.fisher_rhs(k * batch + i);
    ws.scratch.setZero(param_count());
    net_.jacobian_transpose_product(ws.fisher_seed, ws.net, ws.scratch);
    x.col(c) = (rhs.col(c) - ws.scratch) / damping;
  }
  return x.allFinite();
}

}  // namespace kerb::agents
