#include "kerb/agents/mlp.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>

#include "support/alloc_counter.hpp"

namespace kerb::agents {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kStep = 1e-5;  // central-difference step: truncation ~1e-10, rounding ~1e-11

MatrixXd random_matrix(Eigen::Index rows, Eigen::Index cols, sim::Rng& rng, double scale = 1.0) {
  MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = scale * rng.normal();
  }
  return m;
}

// A net with several layers of odd sizes whose pre-activations land on both sides of ELU's kink:
// weights of unit gain and random (not zero) biases.
Mlp odd_net(sim::Rng& rng) {
  Mlp net({3, 7, 5, 4, 2});
  net.init(rng, 1.0);
  for (Eigen::Index l = 0; l < net.layer_count(); ++l) {
    const Eigen::Index start = net.layer_offset(l) + net.weights(l).size();
    for (Eigen::Index i = 0; i < net.bias(l).size(); ++i) net.params()(start + i) = 0.5 * rng.normal();
  }
  return net;
}

// ||a - b|| / ||b||.
double relative_error(const Eigen::Ref<const MatrixXd>& a, const Eigen::Ref<const MatrixXd>& b) {
  return (a - b).norm() / b.norm();
}

TEST(Mlp, ParamCountAndLayoutAreLayerByLayerWeightsThenBiases) {
  const Mlp net({3, 7, 5, 2});
  EXPECT_EQ(net.param_count(), 7 * 4 + 5 * 8 + 2 * 6);
  EXPECT_EQ(net.layer_offset(0), 0);
  EXPECT_EQ(net.layer_offset(1), 7 * 4);
  EXPECT_EQ(net.layer_offset(2), 7 * 4 + 5 * 8);
  EXPECT_EQ(net.weights(1).data(), net.params().data() + 28);
  EXPECT_EQ(net.bias(1).data(), net.params().data() + 28 + 35);
  EXPECT_EQ(net.weights(1).rows(), 5);
  EXPECT_EQ(net.weights(1).cols(), 7);
}

TEST(Mlp, LinearOutputAndEluHiddenLayerMatchHandComputation) {
  // {2 -> 1 -> 2}: h = ELU(w0 . x + b0), out = w1 h + b1, W column-major then b in the flat vector.
  Mlp net({2, 1, 2});
  net.params() << 0.5, -1.0, 0.25, /* W1 */ 2.0, -3.0, /* b1 */ 0.1, 0.2;
  MatrixXd x(2, 2);
  x << 1.0, 1.0,  //
      2.0, -2.0;
  MlpWorkspace ws;
  const MatrixXd& out = net.forward(x, ws);
  const double h0 = std::exp(0.5 - 2.0 + 0.25) - 1.0;  // pre -1.25 < 0: exp(z) - 1
  const double h1 = 0.5 + 2.0 + 0.25;                  // pre 2.75 > 0: identity
  EXPECT_NEAR(out(0, 0), 2.0 * h0 + 0.1, 1e-15);
  EXPECT_NEAR(out(1, 0), -3.0 * h0 + 0.2, 1e-15);
  EXPECT_NEAR(out(0, 1), 2.0 * h1 + 0.1, 1e-15);
  EXPECT_NEAR(out(1, 1), -3.0 * h1 + 0.2, 1e-15);
}

TEST(Mlp, EluMatchesLibmExpm1WithinTwoUlpFromMinusFiftyToFive) {
  // {1 -> 1 -> 1} with unit weights and zero biases: the output is ELU(x).
  Mlp net({1, 1, 1});
  net.params() << 1.0, 0.0, 1.0, 0.0;
  MatrixXd x(1, 60001);
  for (Eigen::Index i = 0; i < x.cols(); ++i) x(0, i) = -50.0 + 55.0 * static_cast<double>(i) / 60000.0;
  MatrixXd tiny(1, 400);  // where e^z - 1 would lose all relative accuracy
  for (Eigen::Index i = 0; i < tiny.cols(); ++i)
    tiny(0, i) = -std::pow(10.0, -1.0 - 0.05 * static_cast<double>(i));
  MlpWorkspace ws;
  for (const MatrixXd* input : {&x, &tiny}) {
    const MatrixXd out = net.forward(*input, ws);
    for (Eigen::Index i = 0; i < input->cols(); ++i) {
      const double z = (*input)(0, i);
      const double expected = z > 0.0 ? z : std::expm1(z);
      ASSERT_LE(std::abs(out(0, i) - expected),
                2.0 * std::numeric_limits<double>::epsilon() * std::abs(expected))
          << "z = " << z;
    }
  }
}

TEST(Mlp, NonFiniteInputsGiveNonFiniteOutputs) {
  Mlp net({1, 1, 1});
  net.params() << 1.0, 0.0, 1.0, 0.0;
  MatrixXd x(1, 3);
  x << std::numeric_limits<double>::quiet_NaN(), -std::numeric_limits<double>::infinity(), 0.5;
  MlpWorkspace ws;
  const MatrixXd& out = net.forward(x, ws);
  EXPECT_TRUE(std::isnan(out(0, 0)));
  EXPECT_EQ(out(0, 1), -1.0);  // ELU(-inf) = -1
  EXPECT_EQ(out(0, 2), 0.5);
}

TEST(Mlp, BackwardParamGradientMatchesCentralDifferences) {
  sim::Rng rng(11);
  Mlp net = odd_net(rng);
  const MatrixXd x = random_matrix(3, 5, rng, 1.5);
  const MatrixXd c = random_matrix(2, 5, rng);  // L = sum(c .* out), so dL/dout = c
  MlpWorkspace ws;
  net.forward(x, ws);
  VectorXd grad = VectorXd::Zero(net.param_count());
  net.backward(c, ws, grad);

  VectorXd fd(net.param_count());
  for (Eigen::Index p = 0; p < net.param_count(); ++p) {
    const double saved = net.params()(p);
    net.params()(p) = saved + kStep;
    const double up = c.cwiseProduct(net.forward(x, ws)).sum();
    net.params()(p) = saved - kStep;
    const double down = c.cwiseProduct(net.forward(x, ws)).sum();
    net.params()(p) = saved;
    fd(p) = (up - down) / (2 * kStep);
  }
  EXPECT_LT(relative_error(grad, fd), 1e-8);
  EXPECT_LT((grad - fd).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(Mlp, BackwardInputGradientMatchesCentralDifferences) {
  sim::Rng rng(12);
  const Mlp net = odd_net(rng);
  MatrixXd x = random_matrix(3, 5, rng, 1.5);
  const MatrixXd c = random_matrix(2, 5, rng);
  MlpWorkspace ws;
  net.forward(x, ws);
  VectorXd grad = VectorXd::Zero(net.param_count());
  MatrixXd d_input;
  net.backward(c, ws, grad, &d_input);

  MatrixXd fd(3, 5);
  for (Eigen::Index j = 0; j < x.cols(); ++j) {
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      const double saved = x(i, j);
      x(i, j) = saved + kStep;
      const double up = c.cwiseProduct(net.forward(x, ws)).sum();
      x(i, j) = saved - kStep;
      const double down = c.cwiseProduct(net.forward(x, ws)).sum();
      x(i, j) = saved;
      fd(i, j) = (up - down) / (2 * kStep);
    }
  }
  ASSERT_EQ(d_input.rows(), 3);
  ASSERT_EQ(d_input.cols(), 5);
  EXPECT_LT(relative_error(d_input, fd), 1e-8);
}

TEST(Mlp, BackwardAddsIntoTheGradientItIsGiven) {
  sim::Rng rng(13);
  const Mlp net = odd_net(rng);
  const MatrixXd x = random_matrix(3, 4, rng);
  const MatrixXd c = random_matrix(2, 4, rng);
  MlpWorkspace ws;
  net.forward(x, ws);
  VectorXd fresh = VectorXd::Zero(net.param_count());
  net.backward(c, ws, fresh);
  VectorXd accumulated = VectorXd::Constant(net.param_count(), 1.0);
  net.backward(c, ws, accumulated);
  EXPECT_LT((accumulated - VectorXd::Constant(net.param_count(), 1.0) - fresh).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Mlp, JvpMatchesCentralDifferencesOfTheForwardPass) {
  sim::Rng rng(14);
  Mlp net = odd_net(rng);
  const MatrixXd x = random_matrix(3, 5, rng, 1.5);
  const VectorXd v = random_matrix(net.param_count(), 1, rng);
  MlpWorkspace ws;
  const MatrixXd jv = net.jvp(x, v, ws);

  const VectorXd saved = net.params();
  net.params() = saved + kStep * v;
  const MatrixXd up = net.forward(x, ws);
  net.params() = saved - kStep * v;
  const MatrixXd down = net.forward(x, ws);
  net.params() = saved;
  const MatrixXd fd = (up - down) / (2 * kStep);
  EXPECT_LT(relative_error(jv, fd), 1e-8);
}

TEST(Mlp, JvpLeavesTheForwardPassForOutputAndBackward) {
  sim::Rng rng(15);
  const Mlp net = odd_net(rng);
  const MatrixXd x = random_matrix(3, 5, rng);
  const VectorXd v = random_matrix(net.param_count(), 1, rng);
  const MatrixXd c = random_matrix(2, 5, rng);
  MlpWorkspace after_forward, after_jvp;
  const MatrixXd out = net.forward(x, after_forward);
  net.jvp(x, v, after_jvp);
  EXPECT_EQ(after_jvp.output(), out);
  VectorXd g1 = VectorXd::Zero(net.param_count()), g2 = VectorXd::Zero(net.param_count());
  net.backward(c, after_forward, g1);
  net.backward(c, after_jvp, g2);
  EXPECT_EQ(g1, g2);
}

TEST(Mlp, BatchedPassesEqualPerSamplePassesAcrossProductChunks) {
  // 2 x 100 x 100 x 2 splits batches into products of 160 samples: 400 samples span three of them.
  sim::Rng rng(16);
  Mlp net({2, 100, 100, 2});
  net.init(rng, 1.0);
  const MatrixXd x = random_matrix(2, 400, rng);
  const MatrixXd c = random_matrix(2, 400, rng);
  const VectorXd v = random_matrix(net.param_count(), 1, rng);
  MlpWorkspace batch_ws, one_ws;
  const MatrixXd out = net.forward(x, batch_ws);
  VectorXd grad = VectorXd::Zero(net.param_count());
  MatrixXd d_input;
  net.backward(c, batch_ws, grad, &d_input);
  const MatrixXd jv = net.jvp(x, v, batch_ws);

  VectorXd grad_sum = VectorXd::Zero(net.param_count());
  MatrixXd d_input_one;
  for (Eigen::Index j = 0; j < x.cols(); ++j) {
    const MatrixXd out_one = net.forward(x.col(j), one_ws);
    EXPECT_LT((out_one - out.col(j)).cwiseAbs().maxCoeff(), 1e-12) << "sample " << j;
    net.backward(c.col(j), one_ws, grad_sum, &d_input_one);
    EXPECT_LT((d_input_one - d_input.col(j)).cwiseAbs().maxCoeff(), 1e-12) << "sample " << j;
    const MatrixXd jv_one = net.jvp(x.col(j), v, one_ws);
    EXPECT_LT((jv_one - jv.col(j)).cwiseAbs().maxCoeff(), 1e-11) << "sample " << j;
  }
  EXPECT_LT(relative_error(grad, grad_sum), 1e-12);
}

// The Jacobian factors give forward mode's J v and reverse mode's J^T u, on nets with three, two, one and
// no hidden layers, across product chunks (400 samples of the 100-unit net), and are rebuilt after the next
// forward pass (stale factors would give the previous input's products).
// The Gram matrix J J^T through the factors against J built explicitly, column by column (J e_p by
// forward mode), for no, one and three hidden layers, in both precisions.
TEST(Mlp, JacobianGramIsTheGramOfTheExplicitJacobian) {
  sim::Rng rng(23);
  Mlp one_hidden({4, 9, 3});
  one_hidden.init(rng, 1.0);
  Mlp linear({3, 2});
  linear.init(rng, 1.0);
  const Mlp deep = odd_net(rng);  // 3 -> 7 -> 5 -> 4 -> 2
  for (const Mlp* net : std::initializer_list<const Mlp*>{&one_hidden, &linear, &deep}) {
    SCOPED_TRACE(net->layer_count());
    const Eigen::Index batch = 5, outputs = net->out_dim();
    const MatrixXd x = random_matrix(net->in_dim(), batch, rng, 1.5);
    MatrixXd jacobian(outputs * batch, net->param_count());  // row k B + i: output k of sample i
    MlpWorkspace ws;
    for (Eigen::Index p = 0; p < net->param_count(); ++p) {
      const MatrixXd jp = net->jvp(x, VectorXd::Unit(net->param_count(), p), ws);
      for (Eigen::Index k = 0; k < outputs; ++k) jacobian.col(p).segment(k * batch, batch) = jp.row(k).transpose();
    }
    const MatrixXd expected = jacobian * jacobian.transpose();
    MatrixXd gram;
    net->forward(x, ws);
    net->jacobian_gram(ws, gram);
    EXPECT_LT(relative_error(gram, expected), 1e-13);
    Mlp single = *net;
    single.set_precision(Precision::kFloat);
    MlpWorkspace wf;
    single.forward(x, wf);
    single.jacobian_gram(wf, gram);
    EXPECT_LT(relative_error(gram, expected), 1e-5);
  }
}

TEST(Mlp, JacobianProductsAgreeWithForwardAndReverseMode) {
  sim::Rng rng(19);
  Mlp wide({2, 100, 100, 6});
  wide.init(rng, 1.0);
  Mlp one_hidden({4, 9, 3});
  one_hidden.init(rng, 1.0);
  const Mlp linear({3, 2});
  const Mlp deep = odd_net(rng);  // 3 -> 7 -> 5 -> 4 -> 2: factors of two layers
  for (const Mlp* net : std::initializer_list<const Mlp*>{&wide, &one_hidden, &linear, &deep}) {
    const Eigen::Index batch = net == &wide ? 400 : 7;
    SCOPED_TRACE(net->layer_count());
    const VectorXd v = random_matrix(net->param_count(), 1, rng);
    MlpWorkspace factored, reference;
    for (int pass = 0; pass < 2; ++pass) {
      const MatrixXd x = random_matrix(net->in_dim(), batch, rng, 1.5);
      const MatrixXd u = random_matrix(net->out_dim(), batch, rng);
      net->forward(x, factored);
      const MatrixXd jv = net->jacobian_product(v, factored);
      EXPECT_LT(relative_error(jv, net->jvp(x, v, reference)), 1e-13) << "pass " << pass;
      VectorXd jtu = VectorXd::Ones(net->param_count()), expected = jtu;  // both add
      net->jacobian_transpose_product(u, factored, jtu);
      net->backward(u, reference, expected);
      EXPECT_LT(relative_error(jtu, expected), 1e-13) << "pass " << pass;
    }
  }
  // Single precision: the same products to float's rounding.
  Mlp single = wide;
  single.set_precision(Precision::kFloat);
  const MatrixXd x = random_matrix(2, 37, rng);
  const MatrixXd u = random_matrix(6, 37, rng);
  const VectorXd v = random_matrix(wide.param_count(), 1, rng);
  MlpWorkspace wd, wf;
  const MatrixXd jd = wide.jvp(x, v, wd);
  single.forward(x, wf);
  EXPECT_LT(relative_error(single.jacobian_product(v, wf), jd), 1e-5);
  VectorXd gd = VectorXd::Zero(wide.param_count()), gf = gd;
  wide.backward(u, wd, gd);
  single.jacobian_transpose_product(u, wf, gf);
  EXPECT_LT(relative_error(gf, gd), 1e-5);
  EXPECT_EQ(single.jacobian_factor_bytes(37), 4u * 6u * 37u * 100u);  // the first hidden layer's
  EXPECT_EQ(wide.jacobian_factor_bytes(37), 8u * 6u * 37u * 100u);
  // Without a forward pass there are no factors to take.
  MlpWorkspace empty;
  VectorXd grad = VectorXd::Zero(wide.param_count());
  EXPECT_THROW(wide.jacobian_product(v, empty), std::invalid_argument);
  EXPECT_THROW(wide.jacobian_transpose_product(u, empty, grad), std::invalid_argument);
  wide.forward(x, wd);
  EXPECT_THROW(wide.jacobian_transpose_product(u.leftCols(5), wd, grad), std::invalid_argument);
}

TEST(Mlp, InitDrawsHeScaledHiddenWeightsScaledOutputWeightsAndZeroBiases) {
  sim::Rng rng(17);
  Mlp net({300, 200, 50});
  net.init(rng, 0.01);
  const auto w0 = net.weights(0);
  const auto w1 = net.weights(1);
  const double var0 = w0.squaredNorm() / static_cast<double>(w0.size());
  const double var1 = w1.squaredNorm() / static_cast<double>(w1.size());
  EXPECT_NEAR(var0, 2.0 / 300.0, 0.03 * 2.0 / 300.0);    // 60 000 draws: ~0.6% standard error
  EXPECT_NEAR(var1, 1e-4 / 200.0, 0.05 * 1e-4 / 200.0);  // 10 000 draws: ~1.4%
  EXPECT_EQ(net.bias(0).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(net.bias(1).cwiseAbs().maxCoeff(), 0.0);

  sim::Rng same(17);
  Mlp again({300, 200, 50});
  again.init(same, 0.01);
  EXPECT_EQ(again.params(), net.params());
}

TEST(Mlp, RejectsBadSizesAndInputs) {
  EXPECT_THROW(Mlp({3}), std::invalid_argument);
  EXPECT_THROW(Mlp({3, 0, 2}), std::invalid_argument);
  const Mlp net({3, 4, 2});
  MlpWorkspace ws;
  EXPECT_THROW(net.forward(MatrixXd::Zero(2, 5), ws), std::invalid_argument);
  net.forward(MatrixXd::Zero(3, 5), ws);
  VectorXd grad = VectorXd::Zero(net.param_count());
  EXPECT_THROW(net.backward(MatrixXd::Zero(2, 4), ws, grad), std::invalid_argument);
  EXPECT_THROW(net.jvp(MatrixXd::Zero(3, 5), VectorXd::Zero(3), ws), std::invalid_argument);
}

TEST(Mlp, PassesAndJacobianProductsDoNotAllocateOnceTheWorkspaceIsSized) {
  if (!kerb::test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off (sanitizer build)";
  sim::Rng rng(18);
  Mlp net({2, 100, 100, 2});
  net.init(rng, 0.01);
  for (const Eigen::Index batch : {1, 64, 4096}) {
    const MatrixXd x = random_matrix(2, batch, rng);
    const MatrixXd c = random_matrix(2, batch, rng);
    const VectorXd v = random_matrix(net.param_count(), 1, rng);
    VectorXd grad = VectorXd::Zero(net.param_count());
    MatrixXd d_input(2, batch);
    MlpWorkspace ws;
    net.forward(x, ws);  // sizes the workspace
    net.backward(c, ws, grad, &d_input);
    net.jacobian_product(v, ws);  // sizes the Jacobian factors
    kerb::test::AllocationGuard guard;
    net.forward(x, ws);
    net.backward(c, ws, grad, &d_input);
    net.jvp(x, v, ws);
    net.backward(c, ws, grad);
    net.jacobian_product(v, ws);  // rebuilds the factors of this forward pass
    net.jacobian_transpose_product(c, ws, grad);
    EXPECT_EQ(guard.count(), 0u) << "batch " << batch;
  }
}

}  // namespace
}  // namespace kerb::agents

namespace kerb::agents {
namespace {

// Single precision computes the same network: outputs, parameter gradients, input gradients and
// the JVP agree with double precision to float's rounding (relative 1e-5 of each result's scale).
TEST(Mlp, FloatPrecisionAgreesWithDouble) {
  Mlp net({3, 100, 100, 2});
  sim::Rng rng(5, 0);
  net.init(rng, 1.0);
  Mlp single = net;
  single.set_precision(Precision::kFloat);
  Eigen::MatrixXd x(3, 37), d_out(2, 37);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal();
  for (Eigen::Index i = 0; i < d_out.size(); ++i) d_out.data()[i] = rng.normal();
  Eigen::VectorXd v(net.param_count());
  for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = rng.normal();
  MlpWorkspace wd, wf;
  const Eigen::MatrixXd yd = net.forward(x, wd), yf = single.forward(x, wf);
  EXPECT_LT((yd - yf).norm(), 1e-5 * yd.norm());
  Eigen::VectorXd gd = Eigen::VectorXd::Zero(net.param_count()), gf = gd;
  Eigen::MatrixXd xd, xf;
  net.backward(d_out, wd, gd, &xd);
  single.backward(d_out, wf, gf, &xf);
  EXPECT_LT((gd - gf).norm(), 1e-5 * gd.norm());
  EXPECT_LT((xd - xf).norm(), 1e-5 * xd.norm());
  const Eigen::MatrixXd jd = net.jvp(x, v, wd), jf = single.jvp(x, v, wf);
  EXPECT_LT((jd - jf).norm(), 1e-5 * jd.norm());
  // backward() adds into its gradient in both precisions.
  Eigen::VectorXd twice = gf;
  single.forward(x, wf);
  single.backward(d_out, wf, twice);
  EXPECT_LT((twice - 2.0 * gf).norm(), 1e-6 * gf.norm());
}

// A float workspace keeps its converted parameters only while they are unchanged: after a change
// through params() or init(), and for another network (a copy changed since) in the same workspace,
// forward() gives what a fresh workspace gives; unchanged, the same output bit for bit.
TEST(Mlp, FloatCopyFollowsEveryChangeOfTheParameters) {
  Mlp net({3, 20, 20, 2}, Precision::kFloat);
  sim::Rng rng(7, 0);
  net.init(rng, 1.0);
  Eigen::MatrixXd x(3, 5);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal();
  const auto fresh = [&x](const Mlp& m) {
    MlpWorkspace ws;
    return Eigen::MatrixXd(m.forward(x, ws));
  };
  MlpWorkspace ws;
  const Eigen::MatrixXd y0 = net.forward(x, ws);
  EXPECT_EQ(Eigen::MatrixXd(net.forward(x, ws)), y0);
  const std::uint64_t before = net.params_version();
  net.params()(net.layer_offset(2)) += 0.5;  // an output weight
  EXPECT_NE(net.params_version(), before);
  const Eigen::MatrixXd y1 = net.forward(x, ws);
  EXPECT_NE(y1, y0);
  EXPECT_EQ(y1, fresh(net));
  Mlp copy = net;  // the same values: the same version
  EXPECT_EQ(copy.params_version(), net.params_version());
  copy.params() *= 0.5;
  EXPECT_EQ(Eigen::MatrixXd(copy.forward(x, ws)), fresh(copy));
  EXPECT_EQ(Eigen::MatrixXd(net.forward(x, ws)), y1);  // back to net, in the workspace copy used
  net.init(rng, 1.0);
  EXPECT_EQ(Eigen::MatrixXd(net.forward(x, ws)), fresh(net));
}

// The float ELU's exponential is accurate to float rounding over the whole negative range.
TEST(Mlp, FloatEluMatchesLibm) {
  Mlp net({1, 1, 1}, Precision::kFloat);
  net.params() << 1.0, 0.0, 1.0, 0.0;  // output = ELU(x)
  MlpWorkspace ws;
  Eigen::MatrixXd x(1, 2001);
  for (Eigen::Index i = 0; i < x.cols(); ++i) x(0, i) = -30.0 + 0.016 * static_cast<double>(i);
  const Eigen::MatrixXd y = net.forward(x, ws);
  for (Eigen::Index i = 0; i < x.cols(); ++i) {
    const double z = static_cast<double>(static_cast<float>(x(0, i)));
    const double expected = z > 0 ? z : std::expm1(z);
    EXPECT_NEAR(y(0, i), expected, 2e-7 * std::max(1.0, std::abs(expected))) << "z = " << z;
  }
}

}  // namespace
}  // namespace kerb::agents
