// The paper's synchronized parallel car-learners (Wen et al., Sec. II-D, Fig. 2): N learners, each
// with its own environment and random streams, collect T steps per iteration with one shared policy;
// their sample sets are kept apart (Parallel CPO classifies each one).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "kerb/agents/collective.hpp"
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
  bool replayed = false;        ///< started from a replayed start (StartReplay), not the task's distribution
  std::uint64_t start_seed = 0;  ///< the environment's reset seed of the episode (its start)
};

/// Which episodes' starts a StartReplay remembers as risky.
enum class ReplaySource {
  kLearners,    ///< the starts of the learners' own episodes with a positive risk (their noisy actions)
  kMeanAction,  ///< the starts of the learners' episodes from which the policy's mean action, rolled out
                ///< in a probe environment when the episode ends, incurs risk (what an evaluation fails)
};

/// Replay of risky starts, a curriculum on the starts where the learners incur risk (in the spirit of
/// prioritized level replay, Jiang, Grefenstette and Rocktaeschel 2021): each learner keeps the reset
/// seeds of its last `capacity` episodes whose start is risky (see ReplaySource), and begins a new
/// episode from one of them, drawn uniformly, with probability `fraction` (else from a fresh seed, the
/// task's start distribution). Steps of replayed episodes are marked in SampleSet::replayed.
struct StartReplay {
  double fraction = 0.0;  ///< in [0, 1): chance that an episode replays a risky start; 0: off
  int capacity = 64;      ///< risky starts each learner remembers (the most recent)
  ReplaySource source = ReplaySource::kLearners;  ///< which starts count as risky

  /// Whether the learners roll the mean action out (on, with ReplaySource::kMeanAction): then each needs
  /// a probe environment.
  bool probes_mean_action() const { return fraction > 0.0 && source == ReplaySource::kMeanAction; }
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
  std::vector<char> replayed;             ///< T, 1 where the step belongs to an episode from a replayed start

  /// Steps in the set.
  Eigen::Index size() const { return rewards.size(); }
};

/// N learners stepping their own environments with a shared policy, on a thread pool.
///
/// Learner i draws its actions from Rng(seed, 2 i) and its episode seeds from Rng(seed, 2 i + 1):
/// keyed by the learner, never by the thread, so a seed gives the same sample sets whatever the
/// number of threads. Episodes continue across iterations; each learner keeps its episode's seed and
/// actions so far, which is all a resumed run needs to continue the episode (save_state()).
/// With a StartReplay, a learner's new episode draws from its episode stream once more (the choice),
/// and once more when it replays (which start).
class ParallelLearners {
 public:
  /// Takes one environment per learner (same spec) and resets each with its own stream; with a replay
  /// of ReplaySource::kMeanAction, also one probe environment per learner (the same environments: the
  /// mean action's rollouts from the learners' starts), else none. Throws std::invalid_argument on a
  /// replay fraction outside [0, 1), a capacity below 1, or probe environments missing or not wanted.
  ParallelLearners(std::vector<std::unique_ptr<sim::Env>> envs, std::uint64_t seed,
                   Eigen::Index steps_per_iteration, StartReplay replay = {},
                   std::vector<std::unique_ptr<sim::Env>> probe_envs = {});

  /// Number of learners.
  std::size_t size() const { return learners_.size(); }
  /// Steps each learner collects per iteration (the paper: 16).
  Eigen::Index steps_per_iteration() const { return steps_; }
  /// The environments' common spec.
  const sim::EnvSpec& spec() const { return learners_.front().env->spec(); }
  /// Learner i's environment (for task-specific inspection).
  sim::Env& env(std::size_t i) { return *learners_[i].env; }
  /// The replay of risky starts (fraction 0: off).
  const StartReplay& replay() const { return replay_; }
  /// The reset seeds of learner i's remembered risky starts, oldest first.
  std::vector<std::uint64_t> risky_starts(std::size_t i) const;

  /// Every learner collects steps_per_iteration() steps with `policy` (observations normalized by
  /// `normalizer` when given; its statistics are not changed here), on `pool`. Results in sets().
  void collect(const GaussianPolicy& policy, const RunningNormalizer* normalizer, ThreadPool& pool);

  /// Spreads the learners over the ranks of `collective` (nullptr, the default: this process steps them
  /// all): collect() steps this rank's share (Collective::share) and gathers every rank's sample sets, so
  /// that sets() is the same on every rank and the same as one process's; save_state() gathers the
  /// learners' states. Every rank must hold the same learners, and make the same calls. A learner's
  /// error on one rank is thrown on every rank (std::runtime_error with its message).
  void set_collective(const Collective* collective) { collective_ = collective; }

  /// The sample sets of the last collect(), one per learner, in learner order.
  const std::vector<SampleSet>& sets() const { return sets_; }

  /// Writes every learner's state into `out`, entries named learner.<i>.*: its action and episode
  /// streams and the episode in progress (its seed, the actions taken so far, its return, risk,
  /// violations and length, and the current observation), and with a StartReplay its remembered risky
  /// starts and whether the episode in progress is replayed. Between collect() calls.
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
    std::vector<std::uint64_t> risky;  // ring of risky starts' seeds (StartReplay), capacity entries
    std::size_t risky_count = 0, risky_next = 0;  // entries filled; where the next one goes
    std::unique_ptr<sim::Env> probe;   // ReplaySource::kMeanAction: the mean action's rollouts
    Eigen::VectorXd probe_observation, probe_risk;
  };
  void collect_one(std::size_t i, const GaussianPolicy& policy, const RunningNormalizer* normalizer);
  // Chooses learner l's next episode's seed (a fresh one, or a replayed risky start) and marks l.running.
  void next_start(Learner& l);
  // Whether the episode that just ended makes its start a risky one (StartReplay::source).
  bool start_is_risky(Learner& l, const GaussianPolicy& policy, const RunningNormalizer* normalizer);

  // Learner i's state entries (save_state()).
  void save_learner(std::size_t i, StateWriter& out) const;

  std::vector<Learner> learners_;
  std::vector<SampleSet> sets_;
  const Collective* collective_ = nullptr;
  Eigen::Index steps_ = 0;
  StartReplay replay_;
};

}  // namespace kerb::agents
