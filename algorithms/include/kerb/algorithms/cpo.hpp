// Constrained Policy Optimization (Achiam et al. 2017) with the risk constraint J_risk <= d_limit and
// the KL trust region, and the paper's Parallel CPO (Wen et al., Algorithm 1), which builds the step
// only from the sample sets of learners whose own linearized problem is feasible.
//
// One CPO step on a set of samples: reward advantages standardized and risk advantages centred over
// the set; g and b the gradients of the reward and risk surrogates mean(rho A) at the old policy;
// x_g = H^-1 g and p = H^-1 b by conjugate gradient on the exact Fisher-vector product (with
// damping); the linearized step (cpo_step.hpp); then a backtracking line search on the exact
// surrogates (omnisafe, safety-starter-agents; docs/paper.md): theta_k + 0.8^j x is accepted when the mean KL
// <= delta, the risk surrogate rose by at most max(-c, 0) and, in cases 2 to 4, the reward surrogate did not
// fall. No acceptable fraction: the old policy stays, and the diagnostics say why.
//
// TRPO and TRPO-Lag (class Trpo) are the same machinery without the constraint: the trust-region step
// on g alone, and the line search without the risk bound.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/algorithms/conjugate_gradient.hpp"
#include "kerb/algorithms/cpo_multi_step.hpp"
#include "kerb/algorithms/cpo_step.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"

namespace kerb::algorithms {

/// How CPO solves its Fisher systems (F + damping I) x = b (cpo.fisher_solve).
enum class FisherSolve {
  kCg,     ///< conjugate gradient, cpo.cg_iterations and cpo.cg_tolerance (the paper's solver)
  kExact,  ///< through the samples' Gram matrix (GaussianPolicy::fisher_solve_after_forward) whenever the
           ///< Fisher's samples are at most kFisherChunk and damping > 0; conjugate gradient otherwise
  kAuto,   ///< kExact where it is the cheaper: a Gram matrix of at most kExactFisherRows rows
};

/// The samples of one chunk of CPO's pool (its Fisher products and line search run chunk by chunk).
inline constexpr Eigen::Index kFisherChunk = 256;

/// FisherSolve::kAuto's bound on the Gram matrix's rows, 2 x actions x samples: where the exact solve
/// costs less than 10 conjugate-gradient iterations on the 2 x 100 policy (bench BM_PolicyFisherSolve:
/// 2.6 x faster at 128 rows, 1.3 x at 256, 1.6 x slower at 512).
inline constexpr Eigen::Index kExactFisherRows = 256;

/// CPO's and Parallel CPO's settings (config section [cpo]).
struct CpoConfig {
  double max_kl =
      1e-3;  ///< delta of the trust region 1/2 x^T H x <= delta and the line search's KL bound (paper: 1e-3)
  double damping = 0.1;    ///< added to the Fisher matrix: (F + damping I); the same for the feasibility test
  int cg_iterations = 15;  ///< conjugate-gradient iterations per solve
  double cg_tolerance = 1e-10;     ///< stop CG early once |residual| <= this x |right-hand side|
  int line_search_steps = 15;      ///< fractions ratio^j, j = 0 .. steps - 1, tried in turn
  double line_search_ratio = 0.8;  ///< backtracking factor
  double fisher_fraction = 1.0;    ///< share of the pool in the Fisher-vector products (every round(1 /
                                 ///< this)-th sample, as TRPO subsamples its Fisher); the gradients, the line
                                 ///< search and the KL always use every sample
  FisherSolve fisher_solve = FisherSolve::kCg;  ///< how (F + damping I) x = b is solved
  LinearizedTolerances tolerances;  ///< thresholds of the degenerate cases
};

/// Whether CPO solves the Fisher of `samples` samples of a policy with `actions` actions exactly (through
/// the Gram matrix) under `config` (FisherSolve), rather than by conjugate gradient.
bool solves_fisher_exactly(const CpoConfig& config, Eigen::Index actions, Eigen::Index samples);

/// Every how many samples the Fisher-vector products take one: round(1 / fisher_fraction), at least 1.
Eigen::Index fisher_stride(const CpoConfig& config);

/// Reads [cpo] keys (cpo.max_kl, cpo.damping, cpo.cg_iterations, cpo.cg_tolerance,
/// cpo.line_search_steps, cpo.line_search_ratio, cpo.fisher_fraction). Throws sim::ConfigError naming the
/// key.
/// The [cpo] keys: their bounds, units and doc lines.
const sim::KeyTable<CpoConfig>& cpo_keys();

CpoConfig load_cpo_config(sim::Config& config);

/// CPO on the pooled samples of all learners, with one constraint or several (cpo_multi_step.hpp; one
/// risk gradient b_i, one solve H^-1 b_i per constraint, the line search bounding each risk surrogate).
///
/// Diagnostics (UpdateDiagnostics::extra, one value each, the same names every iteration):
/// feasible_learners, c, q, r, s, case, lambda, nu, predicted_gain, predicted_risk_change,
/// reward_surrogate_change, risk_surrogate_change, line_search_fraction (0: rejected),
/// line_search_trials, step_norm (the accepted parameter change, Euclidean), cg_residual_g, cg_residual_b,
/// cg_iterations_g, cg_iterations_b (0 where the exact Fisher solve took the place of conjugate gradient,
/// the residuals then those of its solution), c_all (J_risk of every learner's samples minus the limit), then
/// c_<i> and s_<i> for every learner i (s_<i> is NaN where the algorithm does not compute it). These
/// are the first constraint's; each further constraint adds c, r, s, nu, predicted_risk_change,
/// risk_surrogate_change, cg_residual_b, cg_iterations_b, c_all and c_<i> with its suffix
/// (Constraints::suffix, e.g. c_lateral_acceleration). `note` says why a step was not taken.
class Cpo : public Algorithm {
 public:
  /// CPO for the constraint J_risk <= risk_limit. Throws std::invalid_argument on bad settings.
  Cpo(const CpoConfig& config, double risk_limit);
  /// CPO for the constraints J_risk_i <= d_i (1 to 8). Throws std::invalid_argument on bad settings.
  Cpo(const CpoConfig& config, Constraints constraints);
  std::string_view name() const override { return "cpo"; }
  UpdateDiagnostics update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                           sim::Rng& rng) override;
  /// Settings.
  const CpoConfig& config() const { return config_; }
  /// The safe limit d_limit on the first constraint's J_risk.
  double risk_limit() const { return constraints_.limits[0]; }
  /// The constraints.
  const Constraints& constraints() const { return constraints_; }
  AlgorithmState state() const override { return penalty_.state(); }
  void restore(const AlgorithmState& state) override { penalty_.restore(state, name()); }

 protected:
  /// TRPO's form (Trpo): `constrained` false steps by solve_trust_region_step() and its line search
  /// checks only the KL and the reward surrogate; a multiplier (may be null) penalizes the advantages.
  Cpo(const CpoConfig& config, Constraints constraints, bool constrained, RiskPenalty penalty);

  /// Which learners' samples form one step, and how. CPO: every learner everywhere; Parallel CPO
  /// overrides plan_step() with its rule.
  struct StepPlan {
    std::vector<char> reward_learners;  ///< per learner: its samples give g and the reward check
    std::vector<char> risk_learners;    ///< per learner: its samples give b, the Fisher, the KL and the risk
                                        ///< check (a superset of reward_learners)
    Eigen::VectorXd risk_estimates;  ///< J_risk_i for c, per constraint; empty: the risk learners' pooled J_risk
    bool recovery = false;  ///< take the recovery step (planned_recovery_step), whatever the case analysis
    int feasible_learners = 0;          ///< for the diagnostics
    std::vector<double> s_per_learner;  ///< for the diagnostics (NaN where not computed)
  };
  /// Fills `plan` for this iteration's batches (CPO: every learner's samples, c from the pool).
  virtual void plan_step(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                         StepPlan& plan);

  /// S = B^T (H + damping I)^-1 B on the samples of `learners` (risk advantages centred over them; for
  /// one constraint s = b^T H^-1 b): the quantity of Parallel CPO's feasibility tests. Non-finite
  /// entries where CG fails. Uses the step's own scratch: call it from plan_step() only.
  Eigen::MatrixXd pooled_S(std::span<const LearnerBatch> batches, const std::vector<char>& learners,
                           const agents::GaussianPolicy& policy);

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
  // Scratch of one chunk of the pool: the pool's Fisher-vector products and line-search evaluations
  // run chunk by chunk (fixed chunks, so results do not depend on the number of threads).
  struct Chunk {
    Eigen::Index begin = 0, size = 0;
    agents::PolicyWorkspace ws;
    Eigen::VectorXd product, kl_per_sample;
    Eigen::VectorXd risk;  // per constraint
    double reward = 0.0, kl = 0.0;  // sums over the chunk's samples
  };
  // Splits the pool into chunks (the line search's) and the Fisher's samples (the pool, or every k-th
  // sample of it) into chunks of their own, whose forward passes it runs at the current parameters.
  void prepare_chunks(const agents::GaussianPolicy& policy);
  // (F + damping I) v on the Fisher's samples, chunk by chunk, summed in chunk order.
  void pooled_fisher(const agents::GaussianPolicy& policy, const Eigen::VectorXd& v, Eigen::VectorXd& out);

  // Pools the risk learners' samples into samples_ (risk advantages centred over the pool; reward
  // advantages standardized over the reward learners' samples, 0 elsewhere).
  void pool(std::span<const LearnerBatch> batches, const StepPlan& plan);
  // b_i = constraint i's risk surrogate gradient on the pool (into b_[i]), after a forward pass in ws_.
  void risk_gradients(const agents::GaussianPolicy& policy);
  // Evaluates the surrogates (the risk's per constraint) and the KL at the policy's current parameters
  // on the pool.
  void evaluate(const agents::GaussianPolicy& policy, double& reward_change, Eigen::VectorXd& risk_change,
                double& kl);

  CpoConfig config_;
  Constraints constraints_;
  bool constrained_ = true;                      // false: TRPO's step, no constraint
  RiskPenalty penalty_;                          // trpo-lag's multiplier; none for the others
  agents::PolicyWorkspace ws_;
  CgWorkspace cg_ws_;
  Eigen::MatrixXd exact_rhs_, exact_x_;  // the exact solve's right-hand sides and solutions
  std::vector<Chunk> chunks_, fisher_chunks_;
  Eigen::MatrixXd fisher_states_;  // the Fisher's subsample when fisher_fraction < 1
  const Eigen::MatrixXd* fisher_source_ =
      nullptr;  // the Fisher's samples: the pool's states or the subsample
  StepPlan plan_;
  // The pooled samples of the step and their scratch; in_reward_[j]: sample j is a reward learner's.
  PooledSamples samples_;
  std::vector<char> in_reward_;
  Eigen::Index reward_samples_ = 0;
  Eigen::VectorXd weights_, g_, x_g_, step_, theta_;
  std::vector<Eigen::VectorXd> b_, p_;  // per constraint: b_i and H^-1 b_i
};

/// TRPO (Schulman et al. 2015) with CPO's machinery: the natural-gradient step
/// sqrt(2 delta / g^T H^-1 g) H^-1 g by conjugate gradient on the same Fisher, and the same backtracking
/// line search, accepting a fraction whose mean KL <= delta and whose reward surrogate did not fall;
/// the risk is ignored ("trpo") or enters through a multiplier's penalized advantages ("trpo-lag",
/// omnisafe's TRPOLag; lagrangian.hpp). The [cpo] settings are its settings. Diagnostics: CPO's names
/// (c, case, ... with q the only quantity of the step; r, s, nu and cg_*_b are 0), then with a
/// multiplier lagrange_multiplier and j_risk.
class Trpo final : public Cpo {
 public:
  /// TRPO named `name` ("trpo", "trpo-lag") with an optional multiplier. Throws std::invalid_argument on
  /// bad settings.
  Trpo(const CpoConfig& config, double risk_limit, std::unique_ptr<RiskMultiplier> multiplier = nullptr,
       std::string name = "trpo");
  /// The same for several constraints, with one multiplier per constraint in `penalty` (or none).
  Trpo(const CpoConfig& config, Constraints constraints, RiskPenalty penalty, std::string name);
  std::string_view name() const override { return name_; }

 private:
  std::string name_;
};

/// Parallel CPO's reading of its step (config key pcpo.rule). The paper's sentence leaves open which
/// samples carry the constraint once the infeasible learners are left out; these are the readings.
enum class PcpoRule {
  kPaper,              ///< "paper": the step from the pooled samples of the feasible learners alone
  kConstraintFromAll,  ///< "constraint_from_all": as paper, but c = J_risk of every learner's samples
  kRiskFromAll,      ///< "risk_from_all": g from the feasible learners; b, c, the Fisher and the KL from all
  kRecoveryFromAll,  ///< "recovery_from_all": the recovery step on every learner's samples whenever their
                     ///< pooled problem is infeasible; otherwise as paper
};

/// The names of the PcpoRule values, in declaration order.
const std::vector<std::string>& pcpo_rule_names();

/// Reads pcpo.rule (default "paper"). Throws sim::ConfigError naming the key.
/// The [pcpo] section's settings.
struct PcpoSettings {
  PcpoRule rule = PcpoRule::kPaper;  ///< which learners' samples the step comes from
};

/// The [pcpo] key (pcpo.rule).
const sim::KeyTable<PcpoSettings>& pcpo_keys();

PcpoRule load_pcpo_rule(sim::Config& config);

/// Parallel CPO (Wen et al., Algorithm 1): learner i's linearized problem, from its own samples
/// (c_i = J_risk_i - d_limit, s_i with the same damping as the step), is feasible unless c_i > 0 and
/// c_i^2 / s_i > 2 delta (docs/paper.md, erratum 1). The paper's rule: the CPO step is built from the
/// pooled samples of the feasible learners, whose own case analysis decides it; with none feasible,
/// the recovery step on all samples. PcpoRule names the other readings. This class is the whole of
/// Parallel CPO's difference from CPO.
class Pcpo final : public Cpo {
 public:
  /// Parallel CPO with the given reading of its step. Throws std::invalid_argument on bad settings.
  Pcpo(const CpoConfig& config, double risk_limit, PcpoRule rule = PcpoRule::kPaper);
  /// The same for several constraints: learner i is feasible when its own m-constraint problem is
  /// (linearized_feasible(c_i, S_i, delta), every constraint at once).
  Pcpo(const CpoConfig& config, Constraints constraints, PcpoRule rule = PcpoRule::kPaper);
  std::string_view name() const override { return "pcpo"; }
  /// The reading of the step.
  PcpoRule rule() const { return rule_; }

 protected:
  void plan_step(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                 StepPlan& plan) override;

 private:
  // Scratch of one learner's feasibility test.
  struct LearnerScratch {
    agents::PolicyWorkspace ws, fisher_ws;
    CgWorkspace cg;
    Eigen::MatrixXd exact_rhs, exact_x;  // the exact solve's right-hand sides and solutions
    Eigen::VectorXd weights;
    std::vector<Eigen::VectorXd> b, p;  // per constraint
    Eigen::MatrixXd fisher_states;  // the Fisher's subsample of the learner's samples
    Eigen::MatrixXd S;              // B_i^T (H_i + damping I)^-1 B_i
  };
  // S_i = B_i^T (H_i + damping I)^-1 B_i on learner i's own samples (risk advantages centred over
  // them; for one constraint s_i), into its scratch. Learners may be computed in parallel (each has
  // its own scratch).
  const Eigen::MatrixXd& learner_S(std::size_t i, const LearnerBatch& batch, const agents::GaussianPolicy& policy);

  PcpoRule rule_;
  std::vector<LearnerScratch> learner_scratch_;
};

}  // namespace kerb::algorithms
