// A small multilayer perceptron on Eigen with exact reverse-mode (backward) and forward-mode (JVP)
// derivatives: ELU hidden layers, a linear output layer, all parameters in one flat vector.
//
// Batches are column-major: one column per sample, so an input batch is in_dim x B and an output
// batch out_dim x B. Scratch lives in an MlpWorkspace the caller owns; once it is sized for a batch
// size, forward(), backward() and jvp() allocate nothing (for layers of up to 16384 weights, the
// paper's 100 x 100 included: larger ones make Eigen's matrix product take its packing buffers
// from the heap).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "kerb/sim/rng.hpp"

namespace kerb::agents {

/// The arithmetic of an Mlp's passes. Parameters, inputs, outputs and gradients are double in
/// both; kFloat runs the matrix products and activations in single precision (twice the SIMD
/// width: about twice as fast on AVX2), on a float copy of the parameters that a workspace keeps
/// while they stay unchanged (see Mlp::params()).
enum class Precision { kDouble, kFloat };

/// "double" or "float".
const char* precision_name(Precision p);

/// The buffers of one precision (see MlpWorkspace).
template <typename S>
struct MlpBuffers {
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  Matrix input;                 ///< copy of the last forward input, in_dim x B
  std::vector<Matrix> pre;      ///< pre[l] = W_l a_{l-1} + b_l, sizes[l+1] x B (last: the output)
  std::vector<Matrix> act;      ///< act[l] = ELU(pre[l]) for hidden layers l < L-1, sizes[l+1] x B
  std::vector<Matrix> delta;    ///< backward: dL/dpre[l] for hidden layers, sizes[l+1] x B
  std::vector<Matrix> tangent;  ///< jvp: directional derivative of act[l] (last: of the output)
  Vector params;                ///< float: the parameters of the last forward(), converted
  Vector grad, direction;       ///< float: backward's gradient and jvp's direction, converted
  Matrix d_out, d_input;        ///< float: backward's seed and input gradient, converted
  std::vector<Matrix> jacobian;  ///< Jacobian factors: d out_k / d pre[l] for the hidden layers l below the
                                 ///< last, sizes[l+1] x (out_dim B), column block k (B columns) for output k
  bool jacobian_ready = false;   ///< the factors belong to the last forward()
  Matrix gram_inner, gram_factors, gram_top;  ///< jacobian_gram(): a^T a + 1, G^T G, the last hidden G
};

/// Per-call scratch of an Mlp: the last input, per-layer pre-activations and activations, and the
/// buffers of backward() and jvp(), in the network's precision. One workspace per thread; sized on
/// first use for a batch size and reused (resized only when the batch size or the network's sizes
/// change).
struct MlpWorkspace {
  MlpBuffers<double> f64;                    ///< the buffers of Precision::kDouble
  MlpBuffers<float> f32;                     ///< the buffers of Precision::kFloat
  Eigen::MatrixXd output_f32;                ///< kFloat: the last output, converted to double
  Eigen::MatrixXd tangent_f32;               ///< kFloat: the last jvp result, converted to double
  Precision precision = Precision::kDouble;  ///< of the last forward()
  std::uint64_t f32_params_version = 0;      ///< kFloat: the Mlp::params_version() f32.params was converted from (0: none)

  /// Batch size the workspace is sized for (0 before the first use).
  Eigen::Index batch_size() const {
    return precision == Precision::kDouble ? f64.input.cols() : f32.input.cols();
  }
  /// The output of the last forward() or jvp() call, out_dim x B.
  const Eigen::MatrixXd& output() const {
    return precision == Precision::kDouble ? f64.pre.back() : output_f32;
  }
};

/// A fully connected network sizes[0] -> sizes[1] -> ... -> sizes[L]: ELU (alpha = 1) after every
/// hidden layer, linear output. Parameters are stored flat, layer by layer: W_l (sizes[l+1] x
/// sizes[l], column-major), then b_l (sizes[l+1]); the layers are Eigen::Map views into that vector.
class Mlp {
 public:
  /// A network with layer widths `sizes` = {in, h1, ..., out} (at least {in, out}, all >= 1);
  /// parameters zero until init(). Throws std::invalid_argument on bad sizes.
  explicit Mlp(std::vector<Eigen::Index> sizes, Precision precision = Precision::kDouble);

  /// The arithmetic of the passes.
  Precision precision() const { return precision_; }
  /// Changes the arithmetic of the passes (the parameters stay double).
  void set_precision(Precision p) { precision_ = p; }

  /// Draws W_l ~ N(0, gain^2 / fan_in) with gain sqrt(2) (He et al. 2015, the usual choice for the
  /// ReLU family ELU belongs to) for hidden layers and gain output_scale for the output layer;
  /// biases 0. Draws in parameter order from `rng`, so a seed fixes the network.
  void init(sim::Rng& rng, double output_scale);

  /// Layer widths {in, h1, ..., out}.
  const std::vector<Eigen::Index>& sizes() const { return sizes_; }
  /// Input width sizes.front().
  Eigen::Index in_dim() const { return sizes_.front(); }
  /// Output width sizes.back().
  Eigen::Index out_dim() const { return sizes_.back(); }
  /// Number of weight layers L = sizes.size() - 1.
  Eigen::Index layer_count() const { return static_cast<Eigen::Index>(sizes_.size()) - 1; }
  /// Number of parameters, sum_l sizes[l+1] (sizes[l] + 1).
  Eigen::Index param_count() const { return params_.size(); }
  /// All parameters, flat (layout in the class comment), to change: each call gives the parameters a
  /// new version, so a kFloat workspace converts them again at its next forward(). Change them through
  /// the returned reference before the next pass, not by a reference kept from an earlier call.
  Eigen::VectorXd& params() {
    params_version_ = new_params_version();
    return params_;
  }
  /// All parameters, flat.
  const Eigen::VectorXd& params() const { return params_; }
  /// Identifies the parameters' values: unique to every change of any network's parameters (through
  /// params() or init()), kept by copies, which hold the same values.
  std::uint64_t params_version() const { return params_version_; }

  /// Weights of layer l, sizes[l+1] x sizes[l] (a view into params()).
  Eigen::Map<const Eigen::MatrixXd> weights(Eigen::Index l) const;
  /// Biases of layer l, sizes[l+1] (a view into params()).
  Eigen::Map<const Eigen::VectorXd> bias(Eigen::Index l) const;
  /// Offset of layer l's weights in params(); its biases follow them.
  Eigen::Index layer_offset(Eigen::Index l) const { return offsets_[static_cast<std::size_t>(l)]; }

  /// Sizes `ws` for batch size `batch` in this network's precision (no-op if it already is).
  /// forward() does this itself.
  void prepare(MlpWorkspace& ws, Eigen::Index batch) const;

  /// Evaluates the network on x (in_dim x B), keeping what backward() needs in ws; returns the
  /// output (out_dim x B, a reference into ws, valid until ws is used again).
  const Eigen::MatrixXd& forward(const Eigen::Ref<const Eigen::MatrixXd>& x, MlpWorkspace& ws) const;

  /// Reverse mode after forward(x, ws): given d_out = dL/d(output) (out_dim x B), ADDS dL/dparams
  /// into grad_params (param_count()) and, if d_input is given, writes dL/dx (in_dim x B) there.
  void backward(const Eigen::Ref<const Eigen::MatrixXd>& d_out, MlpWorkspace& ws,
                Eigen::Ref<Eigen::VectorXd> grad_params, Eigen::MatrixXd* d_input = nullptr) const;

  /// Forward mode: runs forward(x, ws) and returns J v (out_dim x B), the derivative of the outputs
  /// with respect to the parameters in direction v (param_count(), layout of params()). The
  /// forward activations stay in ws, so ws.output() and backward() can follow.
  const Eigen::MatrixXd& jvp(const Eigen::Ref<const Eigen::MatrixXd>& x,
                             const Eigen::Ref<const Eigen::VectorXd>& v, MlpWorkspace& ws) const;

  /// jvp() for the input of the forward() (or jvp()) call ws holds, reusing its forward pass: only
  /// the tangent sweep runs. The caller guarantees the parameters have not changed since.
  const Eigen::MatrixXd& jvp_after_forward(const Eigen::Ref<const Eigen::VectorXd>& v,
                                           MlpWorkspace& ws) const;

  /// Bytes of the Jacobian factors for a batch of `batch` samples: 8 (double) or 4 (float) x out_dim x
  /// batch x the units of the hidden layers below the last.
  std::size_t jacobian_factor_bytes(Eigen::Index batch) const;

  /// J v (out_dim x B) like jvp_after_forward(), through the Jacobian factors of the forward pass ws
  /// holds: d out_k / d pre[l] per hidden layer below the last, output and sample, built by the first
  /// call after a forward() (out_dim backward sweeps, one matrix product per layer) and kept in ws. No
  /// tangent then crosses a hidden-to-hidden layer: each call saves jvp_after_forward()'s product of
  /// every such layer's weights with the tangent below, and agrees with it to rounding. For many
  /// products on one forward pass (conjugate gradient).
  const Eigen::MatrixXd& jacobian_product(const Eigen::Ref<const Eigen::VectorXd>& v, MlpWorkspace& ws) const;

  /// ADDS J^T u into grad_params (param_count()) for u (out_dim x B): backward(u, ws, grad_params)
  /// through the Jacobian factors (built if the forward pass ws holds has none yet), without backward()'s
  /// product of each hidden-to-hidden layer's transposed weights with the delta above; agrees with it to
  /// rounding.
  void jacobian_transpose_product(const Eigen::Ref<const Eigen::MatrixXd>& u, MlpWorkspace& ws,
                                  Eigen::Ref<Eigen::VectorXd> grad_params) const;

  /// The Gram matrix J J^T of the forward pass ws holds, J (out_dim B x param_count()) the outputs'
  /// Jacobian with respect to the parameters: out_dim B square, row and column k B + i for output k of
  /// sample i (the factors' column-block order). Per layer l with input activations a_{l-1} and factors
  /// G_l = d out / d pre_l, entry ((k, i), (k', j)) gains (G_l(k)_i . G_l(k')_j) (a_{l-1,i} . a_{l-1,j} +
  /// 1), W_l's and b_l's share: two matrix products per layer, never J itself (the per-sample gradient
  /// Gram of, e.g., Goodfellow 2015, "Efficient per-example gradient computations"). Builds the factors
  /// if the forward pass has none yet. For the exact Fisher solve of a small batch.
  void jacobian_gram(MlpWorkspace& ws, Eigen::MatrixXd& gram) const;

 private:
  template <typename S>
  friend struct MlpPasses;

  // A version no network's parameters have had (process-wide, thread-safe; never 0).
  static std::uint64_t new_params_version();

  // Whether ws holds a forward pass of this network in its precision; throws naming `caller` if not.
  void require_forward(const MlpWorkspace& ws, const char* caller) const;

  std::vector<Eigen::Index> sizes_;
  Precision precision_ = Precision::kDouble;
  std::vector<Eigen::Index> offsets_;  // offsets_[l]: start of W_l in params_
  Eigen::VectorXd params_;
  std::uint64_t params_version_ = new_params_version();
};

}  // namespace kerb::agents
