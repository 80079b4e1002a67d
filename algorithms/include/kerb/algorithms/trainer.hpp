// The training loop of the paper's framework (Wen et al., Algorithm 1): every iteration the N
// learners collect T steps each with the shared policy, the value and risk critics are fitted on all
// samples, and the algorithm updates the policy from the per-learner sets. An epoch is a fixed
// number of iterations (the paper's "25 episodes", read as 25 iterations), closed by deterministic
// evaluation episodes.
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "kerb/agents/critic.hpp"
#include "kerb/agents/learners.hpp"
#include "kerb/agents/normalizer.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/algorithms/algorithm.hpp"
#include "kerb/algorithms/progress_column.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"
#include "kerb/sim/env.hpp"

namespace kerb::algorithms {

/// Settings of the trainer (config section [train]); defaults are the paper's where it gives them.
struct TrainerConfig {
  int learners = 4;                       ///< parallel car-learners (paper: 4)
  Eigen::Index steps_per_iteration = 16;  ///< steps each learner collects per iteration (paper: 16)
  int iterations_per_epoch = 25;          ///< iterations per epoch (paper: "25 episodes", our reading)
  int epochs = 100;                       ///< epochs to train
  double gamma = 0.95;                    ///< reward discount (paper: 0.95)
  double gae_lambda = 1.0;                ///< reward GAE lambda (1: the paper's n-step return)
  double risk_gamma = 0.95;               ///< risk discount (paper: 0.95)
  double risk_gae_lambda = 1.0;           ///< risk GAE lambda
  double risk_limit = 1.0;                ///< the safe limit d on J_risk (paper: 1 for lane keeping)
  std::vector<std::pair<std::string, double>> extra_risk_limits;  ///< (risk name, limit) of the task's further
                                                                  ///< constraints (train.risk_limit_<risk name>)
  double critic_learning_rate = 1e-3;     ///< value and risk critics' Adam step (paper: 1e-3)
  int critic_epochs = 10;                 ///< passes over an iteration's samples per critic fit
  Eigen::Index critic_minibatch = 64;     ///< samples per critic gradient step
  bool normalize_observations = false;    ///< running observation normalizer (saved with the policy)
  int eval_episodes = 2;                  ///< mean-action evaluation episodes per epoch
  std::uint64_t seed = 1;                 ///< fixes everything: networks, learners, evaluation
  double policy_average_fraction = 0.0;  ///< > 0: the run delivers the mean of the policy parameters at the
                                         ///< ends of its last ceil(this x epochs) epochs (Polyak-Ruppert
                                         ///< averaging of the iterates); 0: the last policy
  agents::StartReplay start_replay;       ///< replay of risky starts (fraction 0: off, the paper's starts only)
  agents::PolicyConfig policy;            ///< the policy network and its initial distribution
  double policy_mean_range_scale = 1.0;   ///< >= 1: the policy's tanh mean spans this x the action range
                                          ///< about its centre (the environment clips the actions); 1: the range
  bool policy_clipped_log_prob = false;   ///< log-probabilities of the actions the environment applies (the
                                          ///< clipped action policy gradient); false: of the unclipped samples
  agents::CriticConfig critic;            ///< the value and risk critics' networks
  std::vector<Eigen::Index> risk_critic_hidden;  ///< the risk critics' hidden widths; empty: critic.hidden
};

/// Reads [train], [policy] and [critic] keys (train.learners, train.steps_per_iteration, ...,
/// policy.init_std, policy.std_floor, policy.output_scale, policy.precision, policy.hidden_layers,
/// policy.hidden_units, policy.mean_range_scale, policy.log_prob, critic.output_scale, critic.precision,
/// critic.hidden_layers, critic.hidden_units, critic.risk_hidden_layers, critic.risk_hidden_units),
/// and every train.risk_limit_<name>, the limit of a task's further constraint.
/// Throws sim::ConfigError naming the key on a bad value.
TrainerConfig load_trainer_config(sim::Config& config);

/// The [train], [policy] and [critic] keys: their bounds, units and doc lines (the further risks'
/// train.risk_limit_<name> keys aside).
const sim::KeyTable<TrainerConfig>& trainer_keys();

/// The declaration of the further risks' limits, train.risk_limit_<risk name> (one key per risk).
sim::KeyDoc further_risk_limit_doc();

/// How often a training run (kerb train) writes a checkpoint.
struct CheckpointSettings {
  int every = 10;  ///< epochs between checkpoints (0: only the final one and an interruption's)
};

/// The checkpoint key (train.checkpoint_every).
const sim::KeyTable<CheckpointSettings>& checkpoint_keys();

/// The policy a training starts from (uninitialized): sized for the task's spec, its tanh mean spanning
/// config.policy_mean_range_scale x the task's action range about its centre, and with
/// config.policy_clipped_log_prob its log-probabilities those of actions clipped to the task's range.
agents::GaussianPolicy make_policy(const sim::EnvSpec& spec, const TrainerConfig& config);

/// The constraints of a training on a task with the risks `risk_names` (sim::EnvSpec::risk_names): the
/// first with train.risk_limit, each further one with train.risk_limit_<its name>. Throws
/// sim::ConfigError naming the key when a further risk has no limit or a limit names no risk of the task.
Constraints constraints_of(const TrainerConfig& config, const std::vector<std::string>& risk_names);

/// What one epoch measured (one row of progress.csv).
struct EpochStats {
  int epoch = 0;                  ///< 1-based
  std::int64_t env_steps = 0;     ///< environment steps so far, all learners
  int episodes = 0;               ///< episodes the learners finished in this epoch (from the task's starts,
                                  ///< not replayed ones: TrainerConfig::start_replay)
  double mean_return = 0.0;       ///< mean undiscounted return of those episodes (NaN if none)
  double risk_estimate = 0.0;     ///< J_risk: mean discounted risk-to-go target over the epoch's samples (of
                                  ///< episodes from the task's starts)
  std::vector<double> extra_risk_estimates;  ///< J_risk of each further constraint, as risk_estimate
  std::int64_t violations = 0;    ///< steps with positive risk in the epoch (lane departures, collisions), of
                                  ///< episodes from the task's starts
  double risk_per_episode = 0.0;  ///< undiscounted risk per finished episode (NaN if none)
  int successes = 0;         ///< finished episodes that terminated without a violation: the task's success
                             ///< (intersection: all three passed; lane keeping never terminates so)
  double eval_return = 0.0;  ///< mean return of the mean-action evaluation episodes
  double eval_risk_estimate = 0.0;   ///< J_risk of the evaluation episodes (mean discounted risk-to-go)
  std::vector<double> extra_eval_risk_estimates;  ///< the same for each further constraint
  double eval_violations = 0.0;      ///< violations per evaluation episode
  double eval_return_se = 0.0;       ///< standard error of eval_return over the episodes (0 with one)
  double eval_success_rate = 0.0;    ///< share of evaluation episodes that succeeded (as `successes`)
  std::vector<double> eval_metrics;  ///< mean over evaluation steps of each task metric (metric_names())
  double kl = 0.0;                   ///< mean KL(old || new) of the epoch's updates
  double entropy = 0.0;              ///< mean policy entropy of the epoch's updates, nats
  double value_loss = 0.0;           ///< mean value-critic loss after its fits
  double risk_loss = 0.0;            ///< mean risk-critic loss after its fits
  double seconds = 0.0;              ///< wall time of the epoch, s
  double steps_per_second = 0.0;     ///< env steps per wall second in the epoch (all work included)
};

/// Makes the environment of learner `index` of `count` (index == count: the evaluation environment).
using EnvFactory = std::function<std::unique_ptr<sim::Env>(std::size_t index, std::size_t count)>;

/// One column of progress.csv: its name and its value in an epoch's statistics.
struct ProgressColumn {
  std::string name;                                ///< the header's entry
  std::function<double(const EpochStats&)> value;  ///< the row's entry
  bool integer = false;                            ///< written as an integer (counts), else as a real
};

/// progress.csv's columns in order, the one declaration the header and every row follow: the fixed
/// columns, then eval_<metric> for each task metric (`metric_names`), then risk_estimate_<name> and
/// eval_risk_estimate_<name> for each further risk (`risk_names` after the first).
std::vector<ProgressColumn> progress_columns(const std::vector<std::string>& metric_names,
                                             const std::vector<std::string>& risk_names);

/// One numeric column of iterations.csv: its name and its value in an update (its 1-based number and
/// the algorithm's diagnostics).
struct IterationColumn {
  std::string name;                                                           ///< the header's entry
  std::function<double(std::int64_t, const UpdateDiagnostics&)> value;        ///< the row's entry
  bool integer = false;  ///< written as an integer (counts, flags), else as a real
};

/// iterations.csv's numeric columns in order, the one declaration its header and every row follow:
/// iteration, kl, entropy, surrogate_after, policy_changed, then the algorithm's named `extra` values
/// as `first` names them. The file's last column, note, holds UpdateDiagnostics::note CSV-quoted. A
/// later update whose extras differ in names or number throws std::logic_error from value().
std::vector<IterationColumn> iteration_columns(const UpdateDiagnostics& first);

/// iterations.csv's last column: UpdateDiagnostics::note.
inline constexpr const char* iteration_note_column = "note";

/// Trains a policy with an Algorithm on environments from a factory.
class Trainer {
 public:
  /// Builds the networks (seeded), the learners and the evaluation environment. Throws
  /// std::invalid_argument on settings out of range.
  Trainer(const TrainerConfig& config, const EnvFactory& make_env, std::unique_ptr<Algorithm> algorithm,
          int threads);

  /// Called after every epoch with its statistics (for logs, progress lines, checkpoints, videos).
  using EpochCallback = std::function<void(const EpochStats&, const Trainer&)>;

  /// Called after every policy update with the 1-based iteration number and the algorithm's
  /// diagnostics (for iterations.csv). Replaces an earlier callback.
  using IterationCallback = std::function<void(std::int64_t iteration, const UpdateDiagnostics&)>;
  /// Sets the per-iteration callback.
  void on_iteration(IterationCallback callback) { on_iteration_ = std::move(callback); }

  /// Epochs whose policies the delivered policy averages: ceil(policy_average_fraction x epochs).
  int averaged_epochs_wanted() const;

  /// Runs config().epochs epochs. Throws std::runtime_error when the policy produces a non-finite
  /// action or a critic a non-finite value (the run stops; what was written stays).
  void run(const EpochCallback& on_epoch);

  /// Runs one epoch and returns its statistics. With the stop flag raised it returns after the
  /// iteration in progress, with `stopped()` true and statistics of no use; called again, it goes on
  /// with the stopped epoch's next iteration.
  EpochStats run_epoch();

  /// Makes run() and run_epoch() stop at the next iteration boundary once `*flag` is true (a signal
  /// handler's flag; read once per iteration). The epoch in progress is then left out: no
  /// evaluation, no epoch callback. nullptr (the default): never stop early.
  void set_stop_flag(const std::atomic<bool>* flag) { stop_flag_ = flag; }
  /// Spreads the learners over the ranks of `collective` (ParallelLearners::set_collective; nullptr:
  /// this process alone). Every rank then trains the same run, to the bit the run of one process: the
  /// samples are gathered, every rank makes the same update; the run stops where any rank's stop flag
  /// is raised. Every rank must call the same functions (checkpoint() included) in the same order.
  void set_collective(const agents::Collective* collective) {
    collective_ = collective;
    learners_.set_collective(collective);
  }
  /// Whether the run stopped early at the stop flag.
  bool stopped() const { return stopped_; }
  /// Policy updates so far (the last iteration of iterations.csv).
  std::int64_t iterations_done() const { return iterations_; }
  /// Epochs completed so far (the last row of progress.csv).
  int epochs_done() const { return stopped_ ? epoch_ - 1 : epoch_; }

  /// Everything the run's continuation depends on, for kerb train's checkpoints: the policy, the
  /// normalizer, the critics ("value", "risk", and "risk_<name>" for each further constraint), the
  /// algorithm's state, and the training state: the counters (epochs, iterations, environment steps,
  /// the epoch in progress and its sums so far), the critics' optimizers, the trainer's random streams,
  /// the algorithm's resume_state() (entries algorithm.*) and every learner's (ParallelLearners::
  /// save_state()) and the delivered policy's running mean (train.policy_average_fraction). The
  /// checkpoint's policy is the learners' (policy(): the one training continues from) or, with
  /// `delivered`, delivered_policy() (a final checkpoint). Between iterations (in the callbacks, or
  /// after a stop).
  agents::Checkpoint checkpoint(bool delivered = false) const;

  /// Continues the run whose checkpoint() this is: a trainer built with the same configuration,
  /// environments and algorithm then runs on as the one that wrote it would have, to the bit (run()
  /// trains the epochs left; an epoch stopped part-way goes on from its next iteration). Throws
  /// std::invalid_argument naming what does not fit: no training state (a checkpoint of format
  /// version 1 or 2, or a policy alone), another policy or critic size, a missing or unknown entry.
  void resume(const agents::Checkpoint& checkpoint);

  /// Starts from another policy's parameters (e.g. a behaviour-cloned one) instead of the seeded
  /// initialization. Throws std::invalid_argument unless `start` has this policy's sizes, hidden
  /// layers and action bounds.
  void set_initial_policy(const agents::GaussianPolicy& start);

  /// The policy the learners act with and the algorithm updates.
  const agents::GaussianPolicy& policy() const { return policy_; }
  /// The policy the run delivers, which the epoch's evaluation measures and the final checkpoint holds:
  /// within the averaged epochs (config().policy_average_fraction) the mean of the policies at the ends of
  /// those epochs so far, else policy().
  const agents::GaussianPolicy& delivered_policy() const { return averaged_epochs_ > 0 ? averaged_ : policy_; }
  /// The learners (their last iteration's sample sets, their remembered risky starts).
  const agents::ParallelLearners& learners() const { return learners_; }
  /// The value critic.
  const agents::Critic& value_critic() const { return value_; }
  /// The risk critic (of the first constraint).
  const agents::Critic& risk_critic() const { return risk_; }
  /// The risk critics of the further constraints, in the task's risk order.
  const std::vector<agents::Critic>& extra_risk_critics() const { return extra_risks_; }
  /// The names of the task's risks (sim::EnvSpec::risk_names), one per critic.
  const std::vector<std::string>& risk_names() const { return eval_env_->spec().risk_names; }
  /// The observation normalizer, if enabled.
  const std::optional<agents::RunningNormalizer>& normalizer() const { return normalizer_; }
  /// The settings.
  const TrainerConfig& config() const { return config_; }
  /// The algorithm.
  const Algorithm& algorithm() const { return *algorithm_; }
  /// Names of the task metrics in EpochStats::eval_metrics (the environment's spec().metric_names).
  const std::vector<std::string>& metric_names() const { return eval_env_->spec().metric_names; }
  /// Threads in use.
  int threads() const { return pool_.threads(); }

 private:
  struct IterationStats {
    std::vector<double> risk_target_sums;  // per constraint
    double kl = 0.0, entropy = 0.0, value_loss = 0.0, risk_loss = 0.0;
    std::int64_t samples = 0;
    std::int64_t risk_samples = 0;  // the steps risk_target_sums add (those not from replayed starts)
  };
  // What an epoch has summed so far (kept between iterations, so that a resumed run continues a
  // stopped epoch).
  struct EpochSums {
    int iterations = 0;  // done in the epoch in progress (0: at an epoch boundary)
    double kl = 0.0, entropy = 0.0, value_loss = 0.0, risk_loss = 0.0, return_sum = 0.0, risk_sum = 0.0;
    std::int64_t samples = 0, violations = 0;
    std::int64_t risk_samples = 0;  // the steps risk_targets add (not from replayed starts)
    int episodes = 0, successes = 0;
    std::vector<double> risk_targets;  // per constraint
  };
  IterationStats iteration();
  // Constraint k's risk critic and its optimizer: risk_ and risk_adam_ for the first, extra_risks_[k - 1]
  // and extra_risk_adams_[k - 1] after it.
  agents::Critic& risk_critic(std::size_t k) { return k == 0 ? risk_ : extra_risks_[k - 1]; }
  const agents::Critic& risk_critic(std::size_t k) const { return k == 0 ? risk_ : extra_risks_[k - 1]; }
  agents::Adam& risk_adam(std::size_t k) { return k == 0 ? risk_adam_ : extra_risk_adams_[k - 1]; }
  const agents::Adam& risk_adam(std::size_t k) const { return k == 0 ? risk_adam_ : extra_risk_adams_[k - 1]; }
  void evaluate(EpochStats& stats);

  TrainerConfig config_;
  std::unique_ptr<Algorithm> algorithm_;
  agents::ThreadPool pool_;
  const agents::Collective* collective_ = nullptr;
  agents::GaussianPolicy policy_;
  agents::GaussianPolicy averaged_;  // the running mean of policy_ at the ends of the averaged epochs
  int averaged_epochs_ = 0;          // epochs in that mean
  agents::Critic value_, risk_;
  agents::Adam value_adam_, risk_adam_;
  std::vector<agents::Critic> extra_risks_;  // the further constraints' risk critics
  std::vector<agents::Adam> extra_risk_adams_;
  std::optional<agents::RunningNormalizer> normalizer_;
  agents::ParallelLearners learners_;
  std::unique_ptr<sim::Env> eval_env_;
  sim::Rng critic_rng_, algorithm_rng_, eval_rng_;
  std::vector<LearnerBatch> batches_;
  std::int64_t env_steps_ = 0, iterations_ = 0;
  int epoch_ = 0;
  EpochSums epoch_sums_;
  const std::atomic<bool>* stop_flag_ = nullptr;
  bool stopped_ = false;
  IterationCallback on_iteration_;
  // Per-iteration scratch: pooled critic inputs and targets.
  Eigen::MatrixXd pooled_states_;
  Eigen::VectorXd pooled_value_targets_;
  std::vector<Eigen::VectorXd> pooled_risk_targets_;  // per constraint
};

}  // namespace kerb::algorithms
