// The one interface PPO, CPO and Parallel CPO implement: a policy update from the per-learner sample
// sets, after the trainer has computed their advantages and risk estimates.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "kerb/agents/checkpoint.hpp"
#include "kerb/agents/learners.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::algorithms {

/// The constraints J_risk_i <= d_i of a task, one per entry of its risk vector, in that order.
struct Constraints {
  std::vector<std::string> names;  ///< the risk vector's names (sim::EnvSpec::risk_names)
  std::vector<double> limits;      ///< the safe limit d_i of each, in the risk's units

  /// One constraint named "risk" with the limit `limit` (the paper's tasks).
  static Constraints single(double limit) { return {{"risk"}, {limit}}; }
  /// Number of constraints m.
  std::size_t size() const { return limits.size(); }
  /// The suffix of constraint i's names in logs, diagnostics and states: "" for the first (the
  /// task's own risk, under the names of a single constraint), "_<name>" for the others.
  std::string suffix(std::size_t i) const { return i == 0 ? std::string() : "_" + names[i]; }
  /// Throws std::invalid_argument unless there are 1 to 8 constraints, named, with finite limits.
  void check() const;
};

/// One learner's sample set, prepared for a policy update.
struct LearnerBatch {
  const agents::SampleSet* samples =
      nullptr;                      ///< observations (normalized), actions, log-probs, old mean/std
  Eigen::VectorXd advantages;       ///< reward GAE advantages, one per step
  std::vector<Eigen::VectorXd> risk_advantages;  ///< per constraint: the risk GAE advantages, one per step
  Eigen::VectorXd risk_estimates;  ///< per constraint: J_risk of the set, the mean of its discounted risk-to-go
                                   ///< targets (docs/paper.md) over its steps not from replayed starts
  Eigen::Index risk_samples = -1;  ///< steps risk_estimates average over; -1: all the set's

  /// The weight of this set's risk_estimates in a pool: the steps they average over.
  double risk_weight() const {
    return static_cast<double>(risk_samples >= 0 ? risk_samples : samples->size());
  }
};

/// (v - mean(v)) / (std(v) + 1e-8), into `out` (which may be `v`): the standardization of advantages.
void standardize(const Eigen::VectorXd& v, Eigen::VectorXd& out);

/// Several learners' samples pooled in learner order (a fixed order: the same pool whatever the
/// threads), as PPO and CPO update from them.
struct PooledSamples {
  Eigen::MatrixXd states, actions, old_mean, old_std;          ///< obs_dim x N and act_dim x N
  Eigen::VectorXd old_log_probs, advantages;                   ///< N each
  std::vector<Eigen::VectorXd> risk_advantages;                ///< per constraint, N each
  Eigen::VectorXd risk_estimates;  ///< per constraint: J_risk of the pool, the learners' J_risk weighted by
                                   ///< their sample counts

  /// Pools batches[i] for every i with selected[i] != 0 (every batch when selected is nullptr).
  void gather(std::span<const LearnerBatch> batches, const std::vector<char>* selected = nullptr);
  /// Standardizes the reward advantages to mean 0 and std 1 over the pool.
  void standardize_advantages();
  /// Samples in the pool.
  Eigen::Index size() const { return states.cols(); }
};

/// What a policy update reports. Common fields first; algorithm-specific ones in `extra`.
struct UpdateDiagnostics {
  double surrogate_before =
      0.0;  ///< reward surrogate at the old policy (0 by construction for PPO's ratio form)
  double surrogate_after = 0.0;  ///< reward surrogate at the new policy, on the update's samples
  double kl = 0.0;               ///< mean KL(old || new) over the update's samples
  double entropy = 0.0;          ///< mean entropy of the new policy over the update's samples, nats
  int gradient_steps = 0;        ///< optimizer steps (PPO) or accepted line-search steps (CPO)
  bool policy_changed = true;    ///< false when the update kept the old policy (e.g. a rejected step)
  std::vector<std::pair<std::string, double>> extra;  ///< algorithm-specific values, named
  std::string note;  ///< why the update kept the old policy, or other news ("" when nothing to say)
};

/// An algorithm's own state beyond the policy (e.g. a Lagrange multiplier), as checkpoints keep it:
/// named vectors of reals.
using AlgorithmState = agents::NamedValues;

/// For an algorithm that keeps no state: throws std::invalid_argument naming `algorithm` unless `state`
/// is empty.
void require_no_state(std::string_view algorithm, const AlgorithmState& state);

/// A policy-update rule. The trainer owns the critics; an algorithm changes only the policy.
class Algorithm {
 public:
  virtual ~Algorithm() = default;
  /// Short name: "ppo", "cpo", "pcpo".
  virtual std::string_view name() const = 0;
  /// Updates `policy` from the batches of every learner (in learner order); `rng` is the algorithm's
  /// own stream (minibatch shuffles).
  virtual UpdateDiagnostics update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                                   sim::Rng& rng) = 0;

  /// The algorithm's own state that later updates depend on (empty for PPO, CPO, Parallel CPO).
  virtual AlgorithmState state() const { return {}; }
  /// Restores state(). Throws std::invalid_argument naming a missing, unknown or ill-sized entry.
  virtual void restore(const AlgorithmState& state);
  /// What later updates depend on beyond state() and that only a resumed run needs: an optimizer's
  /// moments and step count (PPO's Adam). Empty by default. Kept in checkpoints' training state.
  virtual agents::NamedWords resume_state() const { return {}; }
  /// Restores resume_state(). Throws std::invalid_argument naming a missing, unknown or ill-sized
  /// entry (by default: any entry).
  virtual void restore_resume_state(const agents::NamedWords& state);

  /// Lends the algorithm a thread pool for its own parallel work (the trainer's; nullptr: serial).
  /// Results never depend on the number of threads.
  void set_thread_pool(agents::ThreadPool* pool) { pool_ = pool; }

 protected:
  agents::ThreadPool* pool_ = nullptr;  ///< the lent pool, or nullptr
};

}  // namespace kerb::algorithms
