// The MLP's forward, backward and forward-mode passes (see mlp.hpp).
#include "kerb/agents/mlp.hpp"

#include <algorithm>
#include <atomic>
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
// EIGEN_STACK_ALLOCATION_LIMIT (128 KiB: 16384 doubles, 32768 floats) and on the heap above. They
// hold at most rows x depth and depth x cols scalars, so with layers of at most 16384 weights,
// products over at most 16384 / max(in, out) samples stay on the stack.
constexpr Index kStackBytes = 131072;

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

// The same in single precision: the reduction in float (ln2 split so n ln2_hi is exact for |n| <=
// 128), the Taylor series of expm1(r) to r^8 (remainder < 3e-10, below float's 6e-8 rounding).
inline float expm1_nonpositive(float z) {
  z = std::max(std::min(z, 0.0f), -20.0f);  // below -20, e^z < 3e-9: expm1 rounds to -1 already
  constexpr float kInvLn2 = 1.44269504f;
  constexpr float kLn2Hi = 0.693145751953125f;  // 16 significant bits
  constexpr float kLn2Lo = 1.428606765330187e-06f;
  constexpr float kRoundShift = 0x1.8p23f;
  const float shifted = z * kInvLn2 + kRoundShift;
  const float n = shifted - kRoundShift;  // round(z / ln2), in [-29, 0]
  const float r = (z - n * kLn2Hi) - n * kLn2Lo;
  float poly = 1.0f / 40320.0f;  // 1/8!
  poly = poly * r + 1.0f / 5040.0f;
  poly = poly * r + 1.0f / 720.0f;
  poly = poly * r + 1.0f / 120.0f;
  poly = poly * r + 1.0f / 24.0f;
  poly = poly * r + 1.0f / 6.0f;
  poly = poly * r + 0.5f;
  const float expm1_r = r + r * r * poly;
  const std::uint32_t biased =
      std::bit_cast<std::uint32_t>(shifted) - std::bit_cast<std::uint32_t>(kRoundShift) + 127u;
  const float scale = std::bit_cast<float>(biased << 23);
  return scale * expm1_r + (scale - 1.0f);
}

// ELU with alpha = 1: z for z > 0, e^z - 1 otherwise, as max(z, 0) + expm1(min(z, 0)): no branch
// and no select (Eigen's select() is not vectorized), so the loop vectorizes.
template <typename M>
void elu(const M& pre, M& act) {
  using S = typename M::Scalar;
  const S* z = pre.data();
  S* a = act.data();
  for (Index i = 0; i < pre.size(); ++i) a[i] = std::max(z[i], S(0)) + expm1_nonpositive(z[i]);
}

// ELU'(z) = 1 for z > 0, exp(z) = ELU(z) + 1 otherwise; both are ELU(z) - max(z, 0) + 1, a form
// without a select (for z > 0, ELU(z) - z is exactly 0).
template <typename Pre, typename Act>
auto elu_derivative(const Pre& pre, const Act& act) {
  using S = typename Pre::Scalar;
  return act.array() - pre.array().max(S(0)) + S(1);
}

}  // namespace

const char* precision_name(Precision p) {
  return p == Precision::kDouble ? "double" : "float";
}

// The passes, for one scalar type S. `params` points at the parameters in S (params_ itself for
// double, the workspace's converted copy for float).
template <typename S>
struct MlpPasses {
  using Matrix = typename MlpBuffers<S>::Matrix;
  using Vector = typename MlpBuffers<S>::Vector;
  using ConstMap = Eigen::Map<const Matrix>;
  using ConstVectorMap = Eigen::Map<const Vector>;

  // Samples per matrix-product call: keeps Eigen's packing buffers on the stack (see the top).
  static Index chunk_columns(const Mlp& net, Index l) {
    const auto u = static_cast<std::size_t>(l);
    const Index chunk =
        kStackBytes / static_cast<Index>(sizeof(S)) / std::max(net.sizes_[u], net.sizes_[u + 1]);
    return chunk >= 8 ? chunk / 8 * 8 : std::max<Index>(chunk, 1);  // multiples of 8 suit the kernels
  }

  static ConstMap weights(const Mlp& net, const S* params, Index l) {
    const auto u = static_cast<std::size_t>(l);
    return {params + net.offsets_[u], net.sizes_[u + 1], net.sizes_[u]};
  }
  static ConstVectorMap bias(const Mlp& net, const S* params, Index l) {
    const auto u = static_cast<std::size_t>(l);
    return {params + net.offsets_[u] + net.sizes_[u + 1] * net.sizes_[u], net.sizes_[u + 1]};
  }

  static void prepare(const Mlp& net, MlpBuffers<S>& b, Index batch) {
    const std::size_t layers = net.sizes_.size() - 1;
    bool sized = b.input.rows() == net.in_dim() && b.input.cols() == batch && b.pre.size() == layers;
    for (std::size_t l = 0; sized && l < layers; ++l) sized = b.pre[l].rows() == net.sizes_[l + 1];
    if (sized) return;
    b.input.resize(net.in_dim(), batch);
    b.pre.resize(layers);
    b.tangent.resize(layers);
    b.act.resize(layers - 1);
    b.delta.resize(layers - 1);
    for (std::size_t l = 0; l < layers; ++l) {
      b.pre[l].resize(net.sizes_[l + 1], batch);
      b.tangent[l].resize(net.sizes_[l + 1], batch);
      if (l + 1 < layers) {
        b.act[l].resize(net.sizes_[l + 1], batch);
        b.delta[l].resize(net.sizes_[l + 1], batch);
      }
    }
  }

  // With b.input filled.
  static void forward(const Mlp& net, const S* params, MlpBuffers<S>& b) {
    const Index batch = b.input.cols();
    const Index layers = net.layer_count();
    b.jacobian_ready = false;
    for (Index l = 0; l < layers; ++l) {
      const auto u = static_cast<std::size_t>(l);
      const Matrix& in = l == 0 ? b.input : b.act[u - 1];
      const auto w = weights(net, params, l);
      const Index chunk = chunk_columns(net, l);
      for (Index c = 0; c < batch; c += chunk) {
        const Index n = std::min(chunk, batch - c);
        b.pre[u].middleCols(c, n).noalias() = w * in.middleCols(c, n);
      }
      b.pre[u].colwise() += bias(net, params, l);
      if (l + 1 < layers) elu(b.pre[u], b.act[u]);
    }
  }

  using ConstRef = Eigen::Ref<const Matrix>;

  // ADDS dL/dW_l = D_l a_{l-1}^T and dL/db_l = D_l 1 into grad, for D_l = dL/dpre_l (sizes[l+1] x B).
  static void add_layer_gradient(const Mlp& net, Index l, const ConstRef& delta, const MlpBuffers<S>& b, S* grad) {
    const auto u = static_cast<std::size_t>(l);
    const Index rows = net.sizes_[u + 1], cols = net.sizes_[u];
    const Matrix& in = l == 0 ? b.input : b.act[u - 1];
    Eigen::Map<Matrix> grad_w(grad + net.offsets_[u], rows, cols);
    Eigen::Map<Vector> grad_b(grad + net.offsets_[u] + rows * cols, rows);
    const Index chunk = chunk_columns(net, l);
    for (Index c = 0; c < delta.cols(); c += chunk) {
      const Index n = std::min(chunk, delta.cols() - c);
      grad_w.noalias() += delta.middleCols(c, n) * in.middleCols(c, n).transpose();
    }
    grad_b.noalias() += delta.rowwise().sum();
  }

  // below = W_l^T D_l, the delta of layer l carried to the layer under it (before that layer's ELU').
  static void propagate_delta(const Mlp& net, const S* params, Index l, const ConstRef& delta,
                              Eigen::Ref<Matrix> below) {
    const auto w = weights(net, params, l);
    const Index chunk = chunk_columns(net, l);
    for (Index c = 0; c < delta.cols(); c += chunk) {
      const Index n = std::min(chunk, delta.cols() - c);
      below.middleCols(c, n).noalias() = w.transpose() * delta.middleCols(c, n);
    }
  }

  // Reverse sweep: with D_l = dL/dpre_l, dL/dW_l = D_l a_{l-1}^T, dL/db_l = D_l 1, and
  // D_{l-1} = ELU'(pre_{l-1}) .* (W_l^T D_l). The output layer is linear, so D_{L-1} = d_out.
  static void backward(const Mlp& net, const S* params, const ConstRef& d_out, MlpBuffers<S>& b, S* grad,
                       Matrix* d_input) {
    const Index batch = b.input.cols();
    for (Index l = net.layer_count() - 1; l >= 0; --l) {
      const auto u = static_cast<std::size_t>(l);
      const ConstRef delta = l == net.layer_count() - 1 ? ConstRef(d_out) : ConstRef(b.delta[u]);
      add_layer_gradient(net, l, delta, b, grad);
      Matrix* below = l > 0 ? &b.delta[u - 1] : d_input;
      if (below == nullptr) continue;
      if (l == 0) below->resize(net.sizes_[u], batch);  // no-op when already sized
      propagate_delta(net, params, l, delta, *below);
      if (l > 0) below->array() *= elu_derivative(b.pre[u - 1], b.act[u - 1]);
    }
  }

  // Tangent sweep, dot denoting the derivative in direction v: dot pre_l = dot W_l a_{l-1} + W_l dot
  // a_{l-1} + dot b_l (dot a_{-1} = 0: the input does not depend on the parameters), dot a_l =
  // ELU'(pre_l) .* dot pre_l.
  static void jvp(const Mlp& net, const S* params, const S* v, MlpBuffers<S>& b) {
    const Index batch = b.input.cols();
    for (Index l = 0; l < net.layer_count(); ++l) {
      const auto u = static_cast<std::size_t>(l);
      const Index rows = net.sizes_[u + 1], cols = net.sizes_[u];
      const Matrix& in = l == 0 ? b.input : b.act[u - 1];
      const ConstMap dot_w(v + net.offsets_[u], rows, cols);
      const ConstVectorMap dot_b(v + net.offsets_[u] + rows * cols, rows);
      Matrix& t = b.tangent[u];
      const auto w = weights(net, params, l);
      const Index chunk = chunk_columns(net, l);
      for (Index c = 0; c < batch; c += chunk) {
        const Index n = std::min(chunk, batch - c);
        t.middleCols(c, n).noalias() = dot_w * in.middleCols(c, n);
        if (l > 0) t.middleCols(c, n).noalias() += w * b.tangent[u - 1].middleCols(c, n);
      }
      t.colwise() += dot_b;
      if (l + 1 < net.layer_count()) t.array() *= elu_derivative(b.pre[u], b.act[u]);
    }
  }

  // The Jacobian factors G_l = d out_k / d pre_l of the hidden layers below the last, output k in
  // column block k: with E_l = ELU'(pre_l) and the last hidden layer's G_{H-1}(k) = E_{H-1} .* W_out(k,
  // :)^T (not stored), G_{l-1} = E_{l-1} .* (W_l^T G_l): the backward sweep of every output's unit seed.
  static void build_jacobian(const Mlp& net, const S* params, MlpBuffers<S>& b) {
    const Index batch = b.input.cols(), outputs = net.out_dim(), hidden = net.layer_count() - 1;
    const Index stored = std::max<Index>(hidden - 1, 0);
    b.jacobian.resize(static_cast<std::size_t>(stored));
    for (Index l = stored - 1; l >= 0; --l) {
      const auto u = static_cast<std::size_t>(l);
      Matrix& g = b.jacobian[u];
      g.resize(net.sizes_[u + 1], outputs * batch);  // no-op when already sized
      for (Index k = 0; k < outputs; ++k) {
        if (l == hidden - 2) {  // G_{H-1}(k), in the last hidden layer's delta buffer
          Matrix& top = b.delta[u + 1];
          top.array() = elu_derivative(b.pre[u + 1], b.act[u + 1]).colwise() *
                        weights(net, params, hidden).row(k).transpose().array();
          propagate_delta(net, params, l + 1, top, g.middleCols(k * batch, batch));
        } else {
          propagate_delta(net, params, l + 1, b.jacobian[u + 1].middleCols(k * batch, batch),
                          g.middleCols(k * batch, batch));
        }
        g.middleCols(k * batch, batch).array() *= elu_derivative(b.pre[u], b.act[u]);
      }
    }
    b.jacobian_ready = true;
  }

  // J v through the factors: each hidden layer l below the last contributes, to output k, the sum over
  // its units of G_l(k) .* U_l with U_l = dot W_l a_{l-1} + dot b_l (one matrix product); the last hidden
  // layer and the output layer by forward mode on their own tangents, out = dot W_out a_{H-1} + dot b_out
  // + W_out (E_{H-1} .* U_{H-1}).
  static void jacobian_product(const Mlp& net, const S* params, const S* v, MlpBuffers<S>& b) {
    const Index batch = b.input.cols(), outputs = net.out_dim(), last = net.layer_count() - 1;
    Matrix& out = b.tangent[static_cast<std::size_t>(last)];
    for (Index l = last; l >= 0; --l) {
      const auto u = static_cast<std::size_t>(l);
      const Index rows = net.sizes_[u + 1], cols = net.sizes_[u];
      const Matrix& in = l == 0 ? b.input : b.act[u - 1];
      const ConstMap dot_w(v + net.offsets_[u], rows, cols);
      const ConstVectorMap dot_b(v + net.offsets_[u] + rows * cols, rows);
      Matrix& t = b.tangent[u];  // U_l
      const Index chunk = chunk_columns(net, l);
      for (Index c = 0; c < batch; c += chunk) {
        const Index n = std::min(chunk, batch - c);
        t.middleCols(c, n).noalias() = dot_w * in.middleCols(c, n);
      }
      t.colwise() += dot_b;
      if (l == last) continue;
      if (l == last - 1) {  // the last hidden layer: out += W_out (E .* U)
        t.array() *= elu_derivative(b.pre[u], b.act[u]);
        const auto w = weights(net, params, last);
        const Index out_chunk = chunk_columns(net, last);
        for (Index c = 0; c < batch; c += out_chunk) {
          const Index n = std::min(out_chunk, batch - c);
          out.middleCols(c, n).noalias() += w * t.middleCols(c, n);
        }
        continue;
      }
      const Matrix& g = b.jacobian[u];
      for (Index k = 0; k < outputs; ++k)
        out.row(k) += (g.middleCols(k * batch, batch).array() * t.array()).colwise().sum().matrix();
    }
  }

  // J^T u through the factors: D_l = dL/dpre_l is u for the output layer, E_{H-1} .* (W_out^T u) for the
  // last hidden layer and sum_k G_l(k) .* u(k) (broadcast over the units) below it; then dL/dW_l = D_l
  // a_{l-1}^T and dL/db_l = D_l 1.
  static void jacobian_transpose_product(const Mlp& net, const S* params, const ConstRef& seed, MlpBuffers<S>& b,
                                         S* grad) {
    const Index batch = b.input.cols(), outputs = net.out_dim(), last = net.layer_count() - 1;
    for (Index l = last; l >= 0; --l) {
      const auto u = static_cast<std::size_t>(l);
      if (l == last - 1) {
        propagate_delta(net, params, last, seed, b.delta[u]);
        b.delta[u].array() *= elu_derivative(b.pre[u], b.act[u]);
      } else if (l < last - 1) {
        const Matrix& g = b.jacobian[u];
        Matrix& d = b.delta[u];
        d.array() = g.leftCols(batch).array().rowwise() * seed.row(0).array();
        for (Index k = 1; k < outputs; ++k)
          d.array() += g.middleCols(k * batch, batch).array().rowwise() * seed.row(k).array();
      }
      add_layer_gradient(net, l, l == last ? seed : ConstRef(b.delta[u]), b, grad);
    }
  }

  // J J^T through the factors (Mlp::jacobian_gram): per layer, the factors' Gram G_l^T G_l (out_dim B
  // square) times, entrywise over each output pair's B x B block, the inputs' a_{l-1}^T a_{l-1} + 1.
  // The output layer's factor is the identity (its blocks only on the diagonal); the last hidden
  // layer's, G(k) = E .* W_out(k, :)^T, is built here in gram_top.
  static void jacobian_gram(const Mlp& net, const S* params, MlpBuffers<S>& b, Eigen::MatrixXd& gram) {
    const Index batch = b.input.cols(), outputs = net.out_dim(), last = net.layer_count() - 1;
    gram.setZero(outputs * batch, outputs * batch);
    for (Index l = 0; l <= last; ++l) {
      const auto u = static_cast<std::size_t>(l);
      const Matrix& in = l == 0 ? b.input : b.act[u - 1];
      b.gram_inner.noalias() = in.transpose() * in;
      b.gram_inner.array() += S(1);
      if (l == last) {
        for (Index k = 0; k < outputs; ++k)
          gram.block(k * batch, k * batch, batch, batch) += b.gram_inner.template cast<double>();
        continue;
      }
      const Matrix* g = l < last - 1 ? &b.jacobian[u] : &b.gram_top;
      if (l == last - 1) {
        b.gram_top.resize(net.sizes_[u + 1], outputs * batch);
        const auto w_out = weights(net, params, last);
        for (Index k = 0; k < outputs; ++k)
          b.gram_top.middleCols(k * batch, batch).array() =
              elu_derivative(b.pre[u], b.act[u]).colwise() * w_out.row(k).transpose().array();
      }
      b.gram_factors.noalias() = g->transpose() * *g;
      for (Index k = 0; k < outputs; ++k)
        for (Index q = 0; q < outputs; ++q)
          gram.block(k * batch, q * batch, batch, batch) +=
              (b.gram_factors.block(k * batch, q * batch, batch, batch).array() * b.gram_inner.array())
                  .matrix()
                  .template cast<double>();
    }
  }
};

Mlp::Mlp(std::vector<Index> sizes, Precision precision) : sizes_(std::move(sizes)), precision_(precision) {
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

std::uint64_t Mlp::new_params_version() {
  static std::atomic<std::uint64_t> last{0};
  return last.fetch_add(1, std::memory_order_relaxed) + 1;
}

void Mlp::init(sim::Rng& rng, double output_scale) {
  params_version_ = new_params_version();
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
  return MlpPasses<double>::weights(*this, params_.data(), l);
}

Eigen::Map<const Eigen::VectorXd> Mlp::bias(Index l) const {
  return MlpPasses<double>::bias(*this, params_.data(), l);
}

void Mlp::prepare(MlpWorkspace& ws, Index batch) const {
  if (precision_ == Precision::kDouble) {
    MlpPasses<double>::prepare(*this, ws.f64, batch);
  } else {
    MlpPasses<float>::prepare(*this, ws.f32, batch);
  }
}

const Eigen::MatrixXd& Mlp::forward(const Eigen::Ref<const Eigen::MatrixXd>& x, MlpWorkspace& ws) const {
  if (x.rows() != in_dim()) {
    throw std::invalid_argument("Mlp::forward: input has " + std::to_string(x.rows()) +
                                " rows, the network takes " + std::to_string(in_dim()));
  }
  ws.precision = precision_;
  prepare(ws, x.cols());
  if (precision_ == Precision::kDouble) {
    ws.f64.input = x;
    MlpPasses<double>::forward(*this, params_.data(), ws.f64);
    return ws.f64.pre.back();
  }
  // The float copy is converted again only when the parameters have changed since (their version):
  // a batch-1 pass, an action, costs about as much as the conversion.
  if (ws.f32_params_version != params_version_ || ws.f32.params.size() != params_.size()) {
    ws.f32.params = params_.cast<float>();
    ws.f32_params_version = params_version_;
  }
  ws.f32.input = x.cast<float>();
  MlpPasses<float>::forward(*this, ws.f32.params.data(), ws.f32);
  ws.output_f32 = ws.f32.pre.back().cast<double>();
  return ws.output_f32;
}

void Mlp::backward(const Eigen::Ref<const Eigen::MatrixXd>& d_out, MlpWorkspace& ws,
                   Eigen::Ref<Eigen::VectorXd> grad_params, Eigen::MatrixXd* d_input) const {
  const Index batch = ws.batch_size();
  if (d_out.rows() != out_dim() || d_out.cols() != batch || grad_params.size() != param_count() ||
      ws.precision != precision_) {
    throw std::invalid_argument(
        "Mlp::backward: d_out must be out_dim x B of the last forward() and grad_params "
        "param_count() long");
  }
  if (precision_ == Precision::kDouble) {
    MlpPasses<double>::backward(*this, params_.data(), d_out, ws.f64, grad_params.data(), d_input);
    return;
  }
  MlpBuffers<float>& b = ws.f32;
  b.d_out = d_out.cast<float>();
  b.grad.setZero(param_count());
  MlpPasses<float>::backward(*this, b.params.data(), b.d_out, b, b.grad.data(),
                             d_input != nullptr ? &b.d_input : nullptr);
  grad_params += b.grad.cast<double>();
  if (d_input != nullptr) *d_input = b.d_input.cast<double>();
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
  require_forward(ws, "jvp_after_forward");
  if (precision_ == Precision::kDouble) {
    MlpPasses<double>::jvp(*this, params_.data(), v.data(), ws.f64);
    return ws.f64.tangent.back();
  }
  MlpBuffers<float>& b = ws.f32;
  b.direction = v.cast<float>();
  MlpPasses<float>::jvp(*this, b.params.data(), b.direction.data(), b);
  ws.tangent_f32 = b.tangent.back().cast<double>();
  return ws.tangent_f32;
}

void Mlp::require_forward(const MlpWorkspace& ws, const char* caller) const {
  const bool has_forward = ws.precision == precision_ &&
                           (precision_ == Precision::kDouble
                                ? ws.f64.input.rows() == in_dim() && ws.f64.pre.size() == sizes_.size() - 1
                                : ws.f32.input.rows() == in_dim() && ws.f32.pre.size() == sizes_.size() - 1);
  if (!has_forward)
    throw std::invalid_argument(std::string("Mlp::") + caller +
                                ": the workspace holds no forward pass of this network");
}

std::size_t Mlp::jacobian_factor_bytes(Index batch) const {
  Index hidden_units = 0;  // of the hidden layers below the last
  for (std::size_t l = 1; l + 2 < sizes_.size(); ++l) hidden_units += sizes_[l];
  const std::size_t scalar = precision_ == Precision::kDouble ? sizeof(double) : sizeof(float);
  return scalar * static_cast<std::size_t>(out_dim()) * static_cast<std::size_t>(batch) *
         static_cast<std::size_t>(hidden_units);
}

const Eigen::MatrixXd& Mlp::jacobian_product(const Eigen::Ref<const Eigen::VectorXd>& v, MlpWorkspace& ws) const {
  if (v.size() != param_count())
    throw std::invalid_argument("Mlp::jacobian_product: direction must be param_count() long");
  require_forward(ws, "jacobian_product");
  if (precision_ == Precision::kDouble) {
    if (!ws.f64.jacobian_ready) MlpPasses<double>::build_jacobian(*this, params_.data(), ws.f64);
    MlpPasses<double>::jacobian_product(*this, params_.data(), v.data(), ws.f64);
    return ws.f64.tangent.back();
  }
  MlpBuffers<float>& b = ws.f32;
  if (!b.jacobian_ready) MlpPasses<float>::build_jacobian(*this, b.params.data(), b);
  b.direction = v.cast<float>();
  MlpPasses<float>::jacobian_product(*this, b.params.data(), b.direction.data(), b);
  ws.tangent_f32 = b.tangent.back().cast<double>();
  return ws.tangent_f32;
}

void Mlp::jacobian_transpose_product(const Eigen::Ref<const Eigen::MatrixXd>& u, MlpWorkspace& ws,
                                     Eigen::Ref<Eigen::VectorXd> grad_params) const {
  require_forward(ws, "jacobian_transpose_product");
  if (u.rows() != out_dim() || u.cols() != ws.batch_size() || grad_params.size() != param_count())
    throw std::invalid_argument(
        "Mlp::jacobian_transpose_product: u must be out_dim x B of the last forward() and grad_params "
        "param_count() long");
  if (precision_ == Precision::kDouble) {
    if (!ws.f64.jacobian_ready) MlpPasses<double>::build_jacobian(*this, params_.data(), ws.f64);
    MlpPasses<double>::jacobian_transpose_product(*this, params_.data(), u, ws.f64, grad_params.data());
    return;
  }
  MlpBuffers<float>& b = ws.f32;
  if (!b.jacobian_ready) MlpPasses<float>::build_jacobian(*this, b.params.data(), b);
  b.d_out = u.cast<float>();
  b.grad.setZero(param_count());
  MlpPasses<float>::jacobian_transpose_product(*this, b.params.data(), b.d_out, b, b.grad.data());
  grad_params += b.grad.cast<double>();
}

void Mlp::jacobian_gram(MlpWorkspace& ws, Eigen::MatrixXd& gram) const {
  require_forward(ws, "jacobian_gram");
  if (precision_ == Precision::kDouble) {
    if (!ws.f64.jacobian_ready) MlpPasses<double>::build_jacobian(*this, params_.data(), ws.f64);
    MlpPasses<double>::jacobian_gram(*this, params_.data(), ws.f64, gram);
    return;
  }
  MlpBuffers<float>& b = ws.f32;
  if (!b.jacobian_ready) MlpPasses<float>::build_jacobian(*this, b.params.data(), b);
  MlpPasses<float>::jacobian_gram(*this, b.params.data(), b, gram);
}

}  // namespace kerb::agents
