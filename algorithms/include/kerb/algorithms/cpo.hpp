// Constrained Policy Optimization (Achiam et al. 2017) with the risk constraint J_risk <= d_limit and
// the KL trust region, and the paper's Parallel CPO (Wen et al., Algorithm 1), which builds the step
// only from the sample sets of learners whose own linearized problem is feasible.
//
// One CPO step on a set of samples: reward advantages standardized and risk advantages centred over
// the set; g and b the gradients of the reward and risk surrogates mean(rho A) at the old policy;
// x_g = H^-1 g and p = H^-1 b by conjugate gradient on the exact Fisher-vector product (with
// damping); the linearized step (cpo_step.hpp); then a backtracking line search on the exact
// surrogates (shared/docs/reference-notes.md): theta_k + 0.8^j x is accepted when the mean KL <=
// delta, the risk surrogate rose by at most max(-c, 0) and, in cases 2 to 4, the reward surrogate did
// not fall. No acceptable fraction: the old policy stays, and the diagnostics say why.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/algorithms/conjugate_gradient.hpp"
#include "kerb/algorithms/cpo_step.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::algorithms {

/// CPO's and Parallel CPO's settings (config section [cpo]).
struct CpoConfig {
  double max_kl =
      1e-3;  ///< delta of the trust region 1/2 x^T H x <= delta and the line search's KL bound (paper: 1e-3)
  double damping = 0.1;    ///< added to the Fisher matrix: (F + damping I); the same for the feasibility test
  int cg_iterations = 15;  ///< conjugate-gradient iterations per solve
  double cg_tolerance = 1e-10;      ///< stop CG early once |residual| <= this x |right-hand side|
  int line_search_steps = 15;       ///< fractions ratio^j, j = 0 .. steps - 1, tried in turn
  double line_search_ratio = 0.8;   ///< backtracking factor
  LinearizedTolerances tolerances;  ///< thresholds of the degenerate cases
};

/// Reads [cpo] keys (cpo.max_kl, cpo.damping, cpo.cg_iterations, cpo.cg_tolerance,
/// cpo.line_search_steps, cpo.line_search_ratio). Throws sim::ConfigError naming the key.
CpoConfig load_cpo_config(sim::Config& config);

/// CPO on the pooled samples of all learners.
///
/// Diagnostics (UpdateDiagnostics::extra, one value each, the same names every iteration):
/// feasible_learners, c, q, r, s, case, lambda, nu, predicted_gain, predicted_risk_change,
/// reward_surrogate_change, risk_surrogate_change, line_search_fraction (0: rejected),
/// line_search_trials, step_norm (the accepted parameter change, Euclidean), cg_residual_g, cg_residual_b,
/// then c_<i> and s_<i> for every learner i (s_<i> is NaN where the algorithm does not compute it). `note`
/// says why a step was not taken.
class Cpo : public Algorithm {
 public:
  /// CPO for the constraint J_risk <= risk_limit. Throws std::invalid_argument on bad settings.
  Cpo(const CpoConfig& config, double risk_limit);
  std::string_view name() const override { return "cpo"; }
  UpdateDiagnostics update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                           sim::Rng& rng) override;
  /// Settings.
  const CpoConfig& config() const { return config_; }
  /// The safe limit d_limit on J_risk.
  double risk_limit() const { return risk_limit_; }

 protected:
  /// Marks in `selected` (one entry per batch) the learners whose samples form the step, and writes
  /// their s_i into `s_per_learner` (NaN where not computed). Returns false when none is selected:
  /// the update then takes the recovery step on all samples. CPO selects every learner.
  virtual bool select_learners(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                               std::vector<char>& selected, std::vector<double>& s_per_learner);

  /// s = b^T (H + damping I)^-1 b of learner i's own samples (risk advantages centred over them),
  /// with b^T b in b_norm_sq: the quantity of the feasibility test. Learners may be computed in
  /// parallel (each has its own scratch).
  double learner_s(std::size_t i, const LearnerBatch& batch, const agents::GaussianPolicy& policy,
                   double& b_norm_sq);
  /// Runs task(i) for i in [0, n), on the lent thread pool if there is one.
  template <class Task>
  void for_each_index(std::size_t n, Task&& task) {
    if (pool_ != nullptr && n > 1 && pool_->threads() > 1) {  // one task: no hand-off to a worker
      pool_->parallel_for(n, task);
    } else {
      for (std::size_t i = 0; i < n; ++i) task(i);
    }
  }

 private:
  // Scratch of one learner's feasibility quantities.
  struct LearnerScratch {
    agents::PolicyWorkspace ws;
    CgWorkspace cg;
    Eigen::VectorXd weights, b, p;
  };
  // Scratch of one chunk of the pool: the pool's Fisher-vector products and line-search evaluations
  // run chunk by chunk (fixed chunks, so results do not depend on the number of threads).
  struct Chunk {
    Eigen::Index begin = 0, size = 0;
    agents::PolicyWorkspace ws;
    Eigen::VectorXd product, kl_per_sample;
    double reward = 0.0, risk = 0.0, kl = 0.0;  // sums over the chunk's samples
  };
  // Splits the pool into chunks and runs the forward pass of each at the current parameters.
  void prepare_chunks(const agents::GaussianPolicy& policy);
  // (F + damping I) v on the pool, chunk by chunk, summed in chunk order.
  void pooled_fisher(const agents::GaussianPolicy& policy, const Eigen::VectorXd& v, Eigen::VectorXd& out);

  // Pools the selected learners' samples into samples_ (advantages standardized, risk advantages
  // centred over the pool); returns the pooled J_risk.
  double pool(std::span<const LearnerBatch> batches, const std::vector<char>& selected);
  // Evaluates the surrogates and the KL at the policy's current parameters on the pool.
  void evaluate(const agents::GaussianPolicy& policy, double& reward_change, double& risk_change, double& kl);

  CpoConfig config_;
  double risk_limit_ = 0.0;
  agents::PolicyWorkspace ws_;
  CgWorkspace cg_ws_;
  std::vector<LearnerScratch> learner_scratch_;
  std::vector<Chunk> chunks_;
  std::vector<char> selected_;
  std::vector<double> s_per_learner_;
  // The pooled samples of the step and their scratch.
  PooledSamples samples_;
  Eigen::VectorXd weights_, g_, b_, x_g_, p_, step_, theta_;
};

/// Parallel CPO (Wen et al., Algorithm 1): learner i's linearized problem, from its own samples
/// (c_i = J_risk_i - d_limit, s_i with the same damping as the step), is feasible unless c_i > 0 and
/// c_i^2 / s_i > 2 delta (mission.md, erratum 1); the CPO step is built from the pooled samples of the
/// feasible learners, whose own case analysis decides it; with none feasible, the recovery step on
/// all samples.
class Pcpo final : public Cpo {
 public:
  using Cpo::Cpo;
  std::string_view name() const override { return "pcpo"; }

 protected:
  bool select_learners(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                       std::vector<char>& selected, std::vector<double>& s_per_learner) override;
};

}  // namespace kerb::algorithms
