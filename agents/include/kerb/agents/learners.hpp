// The paper's synchronized parallel car-learners (Wen et al., Sec. II-D, Fig. 2): N learners, each
// with its own environment and random streams, collect T steps per iteration with one shared policy;
// their sample sets are kept apart (Parallel CPO classifies each one).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "kerb/agents/gae.hpp"
#include "kerb/agents/normalizer.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/agents/state_words.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/sim/env.hpp"

namespace kerb::agents {

/// Statistics of one finished episode.
struct EpisodeStats {
  double episode_return = 0.0;  ///< undiscounted sum of rewards
  double risk = 0.0;            ///< undiscounted sum of risks (all entries)
  int violations = 0;           ///< steps with a positive risk (lane departures, collisions)
  int length = 0;               ///< steps
  bool truncated = false;       ///< ended by the time limit (else terminated)
};

/// One learner's samples of one iteration, T steps, column-major (one column per step).
struct SampleSet {
  Eigen::MatrixXd observations;           ///< obs_dim x T, normalized as the policy saw them
  Eigen::MatrixXd raw_observations;       ///< obs_dim x T, as the environment gave them
  Eigen::MatrixXd actions;                ///< act_dim x T, the unclipped samples
  Eigen::VectorXd log_probs;              ///< T, log pi_old(a_t | s_t)
  Eigen::MatrixXd old_mean;               ///< act_dim x T, pi_old's mean (for KL)
  Eigen::MatrixXd old_std;                ///< act_dim x T, pi_old's std (for KL)
  Eigen::VectorXd rewards;                ///< T
  Eigen::MatrixXd risks;                  ///< risk_dim x T
  std::vector<StepEnd> ends;              ///< T, how each step ended
  Eigen::MatrixXd final_observations;     ///< obs_dim x T, normalized; meaningful where ends[t] == kTruncated
  Eigen::VectorXd cut_observation;        ///< obs_dim, normalized observation after the last step (bootstrap)
  std::vector<EpisodeStats> finished;     ///< episodes that ended in this iteration, in order
  std::vector<sim::StepStatus> statuses;  ///< T, the environment's report of each step

  /// Steps in the set.
  Eigen::Index size() const { return rewards.size(); }
};

/// N learners stepping their own environments with a shared policy, on a thread pool.
///
/// Learner i draws its actions from Rng(seed, 2 i) and its episode seeds from Rng(seed, 2 i + 1):
/// keyed by the learner, never by the thread, so a seed gives the same sample sets whatever the
/// number of threads. Episodes continue across iterations; each learner keeps its episode's seed and
/// actions so far, which is all a resumed run needs to continue the episode (save_state()).
class ParallelLearners {
 public:
  /// Takes one environment per learner (same spec) and resets each with its own stream.
  ParallelLearners(std::vector<std::unique_ptr<sim::Env>> envs, std::uint64_t seed,
                   Eigen::Index steps_per_iteration);

  /// Number of learners.
  std::size_t size() const { return learners_.size(); }
  /// Steps each learner collects per iteration (the paper: 16).
  Eigen::Index steps_per_iteration() const { return steps_; }
  /// The environments' common spec.
  const sim::EnvSpec& spec() const { return learners_.front().env->spec(); }
  /// Learner i's environment (for task-specific inspection).
  sim::Env& env(std::size_t i) { return *learners_[i].env; }

  /// Every learner collects steps_per_iteration() steps with `policy` (observations normalized by
  /// `normalizer` when given; its statistics are not changed here), on `pool`. Results in sets().
  void collect(const GaussianPolicy& policy, const RunningNormalizer* normalizer, ThreadPool& pool);

  /// The sample sets of the last collect(), one per learner, in learner order.
  const std::vector<SampleSet>& sets() const { return sets_; }

  /// Writes every learner's state into `out`, entries named learner.<i>.*: its action and episode
  /// streams and the episode in progress (its seed, the actions taken so far, its return, risk,
  /// violations and length, and the current observation). Between collect() calls.
  void save_state(StateWriter& out) const;
  /// Restores save_state() of learners of the same environments: each environment is reset with the
  /// episode's seed and its actions are replayed (environments are deterministic in their seed and
  /// actions), so that every learner continues mid-episode exactly where it was. Throws
  /// std::invalid_argument naming the entry on a missing or ill-sized one, or when the replay does not
  /// end on the saved observation (an environment that is not replayable).
  void restore_state(StateReader& in);

 private:
  struct Learner {
    std::unique_ptr<sim::Env> env;
    sim::Rng actions, episodes;
    Eigen::VectorXd observation;  // raw, current
    EpisodeStats running;         // the episode in progress
    PolicyWorkspace workspace;
    Eigen::MatrixXd state;  // obs_dim x 1, normalized input
    Eigen::VectorXd step_action, risk;
    std::uint64_t episode_seed;       // the reset seed of the episode in progress
    Eigen::MatrixXd episode_actions;  // act_dim x capacity: the episode's actions so far (running.length)
  };
  void collect_one(std::size_t i, const GaussianPolicy& policy, const RunningNormalizer* normalizer);

  std::vector<Learner> learners_;
  std::vector<SampleSet> sets_;
  Eigen::Index steps_ = 0;
};

}  // namespace kerb::agents
