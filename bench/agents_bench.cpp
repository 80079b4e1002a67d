// The Actor-Critic-Risk networks at the paper's sizes (lane keeping: 2 inputs, 2 x 100 ELU; the policy
// has 2 outputs, mu and sigma of the steer, the critics 1): MLP forward and forward + backward at
// batch 1, 64 and 4096, and the policy's Fisher-vector product at batch 64 (4 learners x 16 steps); the
// products of a conjugate-gradient solve on one forward pass, by forward mode and through the Jacobian
// factors, for lane keeping's policy and the intersection's (6 inputs, 3 accelerations).
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <vector>

#include "kerb/agents/mlp.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/conjugate_gradient.hpp"
#include "kerb/sim/rng.hpp"

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

MatrixXd random_matrix(Eigen::Index rows, Eigen::Index cols, kerb::sim::Rng& rng) {
  MatrixXd m(rows, cols);
  for (double& x : m.reshaped()) x = rng.normal();
  return m;
}

kerb::agents::Mlp paper_net(Eigen::Index outputs) {
  kerb::agents::Mlp net({2, 100, 100, outputs});
  kerb::sim::Rng rng(1);
  net.init(rng, 0.01);
  return net;
}

// state.range(0): batch size; state.range(1): outputs (2 policy, 1 critic); state.range(2): 1 for
// single precision.
kerb::agents::Mlp paper_net(const benchmark::State& state) {
  kerb::agents::Mlp net = paper_net(state.range(1));
  if (state.range(2) != 0) net.set_precision(kerb::agents::Precision::kFloat);
  return net;
}

void BM_MlpForward(benchmark::State& state) {
  const Eigen::Index batch = state.range(0);
  const kerb::agents::Mlp net = paper_net(state);
  kerb::sim::Rng rng(2);
  const MatrixXd x = random_matrix(2, batch, rng);
  kerb::agents::MlpWorkspace ws;
  net.forward(x, ws);
  for (auto _ : state) {
    benchmark::DoNotOptimize(net.forward(x, ws).data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_MlpForward)->ArgNames({"batch", "out", "float"})->ArgsProduct({{1, 64, 4096}, {2, 1}, {0, 1}});

void BM_MlpForwardBackward(benchmark::State& state) {
  const Eigen::Index batch = state.range(0);
  const kerb::agents::Mlp net = paper_net(state);
  kerb::sim::Rng rng(3);
  const MatrixXd x = random_matrix(2, batch, rng);
  const MatrixXd d_out = random_matrix(net.out_dim(), batch, rng);
  VectorXd grad = VectorXd::Zero(net.param_count());
  kerb::agents::MlpWorkspace ws;
  net.forward(x, ws);
  for (auto _ : state) {
    net.forward(x, ws);
    net.backward(d_out, ws, grad);
    benchmark::DoNotOptimize(grad.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_MlpForwardBackward)
    ->ArgNames({"batch", "out", "float"})
    ->ArgsProduct({{1, 64, 4096}, {2, 1}, {0, 1}});

// One (F + 0.1 I) v of the paper's lane-keeping policy (2 x 100 ELU, 10 502 parameters).
void BM_PolicyFisherVectorProduct(benchmark::State& state) {
  const Eigen::Index batch = state.range(0);
  kerb::agents::PolicyConfig config;
  if (state.range(1) != 0) config.precision = kerb::agents::Precision::kFloat;
  kerb::agents::GaussianPolicy policy(2, {-0.7853981633974483}, {0.7853981633974483}, config);
  kerb::sim::Rng rng(4);
  policy.init(rng);
  const MatrixXd states = random_matrix(2, batch, rng);
  const VectorXd v = random_matrix(policy.param_count(), 1, rng);
  VectorXd out(policy.param_count());
  kerb::agents::PolicyWorkspace ws;
  policy.fisher_vector_product(states, v, 0.1, ws, out);
  for (auto _ : state) {
    policy.fisher_vector_product(states, v, 0.1, ws, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_PolicyFisherVectorProduct)->ArgNames({"batch", "float"})->ArgsProduct({{64}, {0, 1}});

// The 2 x 100 policy of a task by its actions (1: lane keeping's steer, 2 inputs; 3: the intersection's
// accelerations, 6 inputs), initialized from `rng`.
kerb::agents::GaussianPolicy task_policy(Eigen::Index actions, kerb::sim::Rng& rng) {
  const std::vector<double> low(static_cast<std::size_t>(actions), -3.0), high(static_cast<std::size_t>(actions), 3.0);
  kerb::agents::PolicyConfig config;
  config.output_scale = 1.0;
  kerb::agents::GaussianPolicy policy(actions == 1 ? 2 : 6, low, high, config);
  policy.init(rng);
  return policy;
}

// One (F + 0.01 I) v after a forward pass, as conjugate gradient takes them: state.range(0) the batch,
// range(1) the actions (1: lane keeping's steer, 2 inputs; 3: the intersection's accelerations, 6
// inputs), range(2) 1 through the Jacobian factors (built before the timing, as CG's first product does
// once per solve), 0 by forward mode.
void BM_PolicyFisherProductAfterForward(benchmark::State& state) {
  const Eigen::Index batch = state.range(0), actions = state.range(1);
  kerb::sim::Rng rng(5);
  const kerb::agents::GaussianPolicy policy = task_policy(actions, rng);
  const MatrixXd states = random_matrix(policy.observation_dim(), batch, rng);
  const VectorXd v = random_matrix(policy.param_count(), 1, rng);
  VectorXd out(policy.param_count());
  kerb::agents::PolicyWorkspace ws;
  ws.factored_fisher = state.range(2) != 0;
  policy.forward(states, ws);
  policy.fisher_vector_product_after_forward(v, 0.01, ws, out);
  for (auto _ : state) {
    policy.fisher_vector_product_after_forward(v, 0.01, ws, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_PolicyFisherProductAfterForward)
    ->ArgNames({"batch", "actions", "factored"})
    ->ArgsProduct({{64, 256}, {1, 3}, {0, 1}});

// One solve of (F + 0.01 I) x = b on a fresh forward pass, as CPO solves for its step: range(0) the
// batch, range(1) the actions (as above), range(2) the method: 10 or 15 conjugate-gradient iterations
// through the Jacobian factors (training stops after about 10 at its tolerance; the benchmarks of the
// updates run 15), or 0, the exact solve through the samples' Gram matrix
// (GaussianPolicy::fisher_solve_after_forward). Each includes the forward pass and the factors.
void BM_PolicyFisherSolve(benchmark::State& state) {
  const Eigen::Index batch = state.range(0), actions = state.range(1);
  const int cg_iterations = static_cast<int>(state.range(2));
  kerb::sim::Rng rng(5);
  const kerb::agents::GaussianPolicy policy = task_policy(actions, rng);
  const MatrixXd states = random_matrix(policy.observation_dim(), batch, rng);
  const VectorXd b = random_matrix(policy.param_count(), 1, rng);
  VectorXd x(policy.param_count());
  kerb::agents::PolicyWorkspace ws;
  kerb::algorithms::CgWorkspace cg;
  auto solve = [&] {
    policy.forward(states, ws);
    if (cg_iterations == 0) {
      policy.fisher_solve_after_forward(b, 0.01, ws, x);
      return;
    }
    auto fvp = [&](const VectorXd& v, VectorXd& out) { policy.fisher_vector_product_after_forward(v, 0.01, ws, out); };
    kerb::algorithms::conjugate_gradient(fvp, b, cg_iterations, 0.0, x, cg);
  };
  solve();  // sizes every buffer
  for (auto _ : state) {
    solve();
    benchmark::DoNotOptimize(x.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_PolicyFisherSolve)
    ->ArgNames({"batch", "actions", "cg_iterations"})
    ->ArgsProduct({{16, 64, 128, 256}, {1, 3}, {0, 10, 15}});

}  // namespace
