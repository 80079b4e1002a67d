// The MLP's forward, backward and forward-mode passes (see mlp.hpp).
#include "kerb/agents/mlp.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>

namespace kerb::agents {
namespace {

using Eigen::Index;

// Eigen allocates each of a matrix product's two packing buffers on the stack up to
// EIGEN_STACK_ALLOCATION_LIMIT (128 KiB: 16384 doubles) and on the heap above. They hold at most
// rows x depth and depth x cols doubles, so with layers of at most 16384 weights, products over at
// most 16384 / max(in, out) samples stay on the stack.
constexpr Index kStackDoubles = 16384;

// expm1(z) = e^z - 1 for z <= 0 (larger z are taken as 0), within 2 ulp of libm's expm1, as
// straight-line code the compiler vectorizes (libm's expm1 is a call per entry, and glibc picks its
// implementation by CPU, so its last bit may differ between machines). Cody-Waite reduction
// z = n ln2 + r, |r| <= ln2 / 2 (Cody and Waite 1980; the split of ln2 is fdlibm's), the Taylor
// series of expm1(r) to r^13 (remainder < 4e-18), then expm1(z) = 2^n expm1(r) + (2^n - 1).
inline double expm1_nonpositive(double z) {
  z = std::max(std::min(z, 0.0), -40.0);  // below -40, e^z < 5e-18: expm1 rounds to -1 already
  constexpr double kInvLn2 = 1.44269504088896338700e+00;
  constexpr double kLn2Hi = 6.93147180369123816490e-01;  // 32 significant bits: n kLn2Hi is exact
  constexpr double kLn2Lo = 1.90821492927058770002e-10;
  constexpr double kRoundShift = 0x1.8p52;  // adding it rounds to an integer, kept in the low mantissa bits
  const double shifted = z * kInvLn2 + kRoundShift;
  const double n = shifted - kRoundShift;  // round(z / ln2), in [-58, 0]
  const double r = (z - n * kLn2Hi) - n * kLn2Lo;
  const double r2 = r * r;
  // Odd and even terms as two shorter Horner chains in r^2.
  double odd = 1.0 / 6227020800.0;  // 1/13!
  odd = odd * r2 + 1.0 / 39916800.0;
  odd = odd * r2 + 1.0 / 362880.0;
  odd = odd * r2 + 1.0 / 5040.0;
  odd = odd * r2 + 1.0 / 120.0;
  odd = odd * r2 + 1.0 / 6.0;
  odd = odd * r2 + 1.0;
  double even = 1.0 / 479001600.0;  // 1/12!
  even = even * r2 + 1.0 / 3628800.0;
  even = even * r2 + 1.0 / 40320.0;
  even = even * r2 + 1.0 / 720.0;
  even = even * r2 + 1.0 / 24.0;
  even = even * r2 + 0.5;
  const double expm1_r = r * odd + r2 * even;
  // 2^n from its bits: the biased exponent n + 1023 in bits 52..62.
  const std::uint64_t biased =
      std::bit_cast<std::uint64_t>(shifted) - std::bit_cast<std::uint64_t>(kRoundShift) + 1023;
  const double scale = std::bit_cast<double>(biased << 52);
  return scale * expm1_r + (scale - 1.0);
}

// ELU with alpha = 1: z for z > 0, e^z - 1 otherwise, as max(z, 0) + expm1(min(z, 0)): no branch
// and no select (Eigen's select() is not vectorized), so the loop vectorizes.
void elu(const Eigen::MatrixXd& pre, Eigen::MatrixXd& act) {
  const double* z = pre.data();
  double* a = act.data();
  for (Index i = 0; i < pre.size(); ++i) a[i] = std::max(z[i], 0.0) + expm1_nonpositive(z[i]);
}

// ELU'(z) = 1 for z > 0, exp(z) = ELU(z) + 1 otherwise; both are ELU(z) - max(z, 0) + 1, a form
// without a select (for z > 0, ELU(z) - z is exactly 0).
template <typename Pre, typename Act>
auto elu_derivative(const Pre& pre, const Act& act) {
  return act.array() - pre.array().max(0.0) + 1.0;
}

}  // namespace

Mlp::Mlp(std::vector<Index> sizes) : sizes_(std::move(sizes)) {
  if (sizes_.size() < 2) throw std::invalid_argument("Mlp: needs at least an input and an output size");
  for (const Index n : sizes_) {
    if (n < 1) throw std::invalid_argument("Mlp: every layer width must be >= 1, got " + std::to_string(n));
  }
  Index offset = 0;
  for (std::size_t l = 0; l + 1 < sizes_.size(); ++l) {
    offsets_.push_back(offset);
    offset += sizes_[l + 1] * (sizes_[l] + 1);
  }
  params_.setZero(offset);
}

void Mlp::init(sim::Rng& rng, double output_scale) {
  const Index last = layer_count() - 1;
  for (Index l = 0; l <= last; ++l) {
    const Index fan_in = sizes_[static_cast<std::size_t>(l)];
    const Index fan_out = sizes_[static_cast<std::size_t>(l) + 1];
    const double gain = l == last ? output_scale : std::sqrt(2.0);
    const double scale = gain / std::sqrt(static_cast<double>(fan_in));
    double* w = params_.data() + layer_offset(l);
    for (Index i = 0; i < fan_out * fan_in; ++i) w[i] = scale * rng.normal();
    for (Index i = 0; i < fan_out; ++i) w[fan_out * fan_in + i] = 0.0;
  }
}

Eigen::Map<const Eigen::MatrixXd> Mlp::weights(Index l) const {
  const auto u = static_cast<std::size_t>(l);
  return {params_.data() + offsets_[u], sizes_[u + 1], sizes_[u]};
}

Eigen::Map<const Eigen::VectorXd> Mlp::bias(Index l) const {
  const auto u = static_cast<std::size_t>(l);
  return {params_.data() + offsets_[u] + sizes_[u + 1] * sizes_[u], sizes_[u + 1]};
}

Index Mlp::chunk_columns(Index l) const {
  const auto u = static_cast<std::size_t>(l);
  const Index chunk = kStackDoubles / std::max(sizes_[u], sizes_[u + 1]);
  return chunk >= 8 ? chunk / 8 * 8 : std::max<Index>(chunk, 1);  // multiples of 8 suit the kernels
}

void Mlp::prepare(MlpWorkspace& ws, Index batch) const {
  const std::size_t layers = sizes_.size() - 1;
  bool sized = ws.input.rows() == in_dim() && ws.input.cols() == batch && ws.pre.size() == layers;
  for (std::size_t l = 0; sized && l < layers; ++l) sized = ws.pre[l].rows() == sizes_[l + 1];
  if (sized) return;
  ws.input.resize(in_dim(), batch);
  ws.pre.resize(layers);
  ws.tangent.resize(layers);
  ws.act.resize(layers - 1);
  ws.delta.resize(layers - 1);
  for (std::size_t l = 0; l < layers; ++l) {
    ws.pre[l].resize(sizes_[l + 1], batch);
    ws.tangent[l].resize(sizes_[l + 1], batch);
    if (l + 1 < layers) {
      ws.act[l].resize(sizes_[l + 1], batch);
      ws.delta[l].resize(sizes_[l + 1], batch);
    }
  }
}

const Eigen::MatrixXd& Mlp::forward(const Eigen::Ref<const Eigen::MatrixXd>& x, MlpWorkspace& ws) const {
  if (x.rows() != in_dim()) {
    throw std::invalid_argument("Mlp::forward: input has " + std::to_string(x.rows()) +
                                " rows, the network takes " + std::to_string(in_dim()));
  }
  const Index batch = x.cols();
  prepare(ws, batch);
  ws.input = x;
  const Index layers = layer_count();
  for (Index l = 0; l < layers; ++l) {
    const auto u = static_cast<std::size_t>(l);
    const Eigen::MatrixXd& in = l == 0 ? ws.input : ws.act[u - 1];
    const auto w = weights(l);
    const Index chunk = chunk_columns(l);
    for (Index c = 0; c < batch; c += chunk) {
      const Index n = std::min(chunk, batch - c);
      ws.pre[u].middleCols(c, n).noalias() = w * in.middleCols(c, n);
    }
    ws.pre[u].colwise() += bias(l);
    if (l + 1 < layers) elu(ws.pre[u], ws.act[u]);
  }
  return ws.pre.back();
}

void Mlp::backward(const Eigen::Ref<const Eigen::MatrixXd>& d_out, MlpWorkspace& ws,
                   Eigen::Ref<Eigen::VectorXd> grad_params, Eigen::MatrixXd* d_input) const {
  const Index batch = ws.batch_size();
  if (d_out.rows() != out_dim() || d_out.cols() != batch || grad_params.size() != param_count()) {
    throw std::invalid_argument(
        "Mlp::backward: d_out must be out_dim x B of the last forward() and grad_params "
        "param_count() long");
  }
  // Reverse sweep: with D_l = dL/dpre_l, dL/dW_l = D_l a_{l-1}^T, dL/db_l = D_l 1, and
  // D_{l-1} = ELU'(pre_{l-1}) .* (W_l^T D_l). The output layer is linear, so D_{L-1} = d_out.
  for (Index l = layer_count() - 1; l >= 0; --l) {
    const auto u = static_cast<std::size_t>(l);
    const Index rows = sizes_[u + 1], cols = sizes_[u];
    using ConstRef = Eigen::Ref<const Eigen::MatrixXd>;
    const ConstRef delta = l == layer_count() - 1 ? ConstRef(d_out) : ConstRef(ws.delta[u]);
    const Eigen::MatrixXd& in = l == 0 ? ws.input : ws.act[u - 1];
    Eigen::Map<Eigen::MatrixXd> grad_w(grad_params.data() + offsets_[u], rows, cols);
    Eigen::Map<Eigen::VectorXd> grad_b(grad_params.data() + offsets_[u] + rows * cols, rows);
    const auto w = weights(l);
    const Index chunk = chunk_columns(l);
    for (Index c = 0; c < batch; c += chunk) {
      const Index n = std::min(chunk, batch - c);
      grad_w.noalias() += delta.middleCols(c, n) * in.middleCols(c, n).transpose();
    }
    grad_b.noalias() += delta.rowwise().sum();
    Eigen::MatrixXd* below = l > 0 ? &ws.delta[u - 1] : d_input;
    if (below == nullptr) continue;
    if (l == 0) below->resize(cols, batch);  // no-op when the caller sized it
    for (Index c = 0; c < batch; c += chunk) {
      const Index n = std::min(chunk, batch - c);
      below->middleCols(c, n).noalias() = w.transpose() * delta.middleCols(c, n);
    }
    if (l > 0) below->array() *= elu_derivative(ws.pre[u - 1], ws.act[u - 1]);
  }
}

const Eigen::MatrixXd& Mlp::jvp(const Eigen::Ref<const Eigen::MatrixXd>& x,
                                const Eigen::Ref<const Eigen::VectorXd>& v, MlpWorkspace& ws) const {
  if (v.size() != param_count())
    throw std::invalid_argument("Mlp::jvp: direction must be param_count() long");
  forward(x, ws);
  return jvp_after_forward(v, ws);
}

const Eigen::MatrixXd& Mlp::jvp_after_forward(const Eigen::Ref<const Eigen::VectorXd>& v,
                                              MlpWorkspace& ws) const {
  if (v.size() != param_count())
    throw std::invalid_argument("Mlp::jvp: direction must be param_count() long");
  if (ws.input.rows() != in_dim() || ws.pre.size() != sizes_.size() - 1)
    throw std::invalid_argument(
        "Mlp::jvp_after_forward: the workspace holds no forward pass of this network");
  const Index batch = ws.batch_size();
  // Tangent sweep, dot denoting the derivative in direction v: dot pre_l = dot W_l a_{l-1} + W_l dot a_{l-1}
  // + dot b_l (dot a_{-1} = 0: the input does not depend on the parameters), dot a_l = ELU'(pre_l) .* dot
  // pre_l.
  for (Index l = 0; l < layer_count(); ++l) {
    const auto u = static_cast<std::size_t>(l);
    const Index rows = sizes_[u + 1], cols = sizes_[u];
    const Eigen::MatrixXd& in = l == 0 ? ws.input : ws.act[u - 1];
    const Eigen::Map<const Eigen::MatrixXd> dot_w(v.data() + offsets_[u], rows, cols);
    const Eigen::Map<const Eigen::VectorXd> dot_b(v.data() + offsets_[u] + rows * cols, rows);
    Eigen::MatrixXd& t = ws.tangent[u];
    const auto w = weights(l);
    const Index chunk = chunk_columns(l);
    for (Index c = 0; c < batch; c += chunk) {
      const Index n = std::min(chunk, batch - c);
      t.middleCols(c, n).noalias() = dot_w * in.middleCols(c, n);
      if (l > 0) t.middleCols(c, n).noalias() += w * ws.tangent[u - 1].middleCols(c, n);
    }
    t.colwise() += dot_b;
    if (l + 1 < layer_count()) t.array() *= elu_derivative(ws.pre[u], ws.act[u]);
  }
  return ws.tangent.back();
}

}  // namespace kerb::agents
