// The environment interface every task implements, and a batched API that steps many together.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "kerb/sim/rng.hpp"

namespace kerb::sim {

/// Static description of an environment: sizes, bounds and names (EnvPool-style spec).
struct EnvSpec {
  std::string name;                            ///< task name, e.g. "lane_keeping"
  std::vector<std::string> observation_names;  ///< one per observation entry, with units
  std::vector<std::string> action_names;       ///< one per action entry, with units
  std::vector<std::string> risk_names;         ///< one per constraint (risk vector entry)
  std::vector<std::string> metric_names;       ///< task metrics of a step (Env::task_metrics()), with units
  std::vector<double> action_low;              ///< lower action bounds (actions are clipped to them)
  std::vector<double> action_high;             ///< upper action bounds
  int max_episode_steps = 0;                   ///< time limit, steps (truncation)
  double control_period_s = 0.0;               ///< simulated time per step, s

  /// Observation size.
  std::size_t observation_dim() const { return observation_names.size(); }
  /// Action size.
  std::size_t action_dim() const { return action_names.size(); }
  /// Number of constraints (risk entries).
  std::size_t risk_dim() const { return risk_names.size(); }
};

/// Whether a step was carried out.
enum class StepStatus : std::uint8_t {
  kOk = 0,             ///< the step ran
  kInvalidAction = 1,  ///< the action had a non-finite entry: nothing changed, reward and risk are 0
  kBadBufferSize = 2,  ///< a buffer's size does not match the spec: nothing changed or written
};

/// What one step returns besides the observation and risk buffers.
struct StepResult {
  double reward = 0.0;      ///< reward of this transition
  bool terminated = false;  ///< the episode truly ended (do not bootstrap)
  bool truncated = false;   ///< the time limit cut the episode (bootstrap from the observation)
  StepStatus status = StepStatus::kOk;
};

/// An environment. reset() and step() write into caller-provided buffers and never allocate.
class Env {
 public:
  virtual ~Env() = default;
  /// The static spec (sizes, bounds, names).
  virtual const EnvSpec& spec() const = 0;
  /// Starts an episode; the seed fixes its random start. Writes the first observation (its size must
  /// be the spec's, else std::invalid_argument).
  virtual void reset(std::uint64_t seed, std::span<double> observation) = 0;
  /// Advances one control period with `action` (clipped to the bounds). Writes the next observation
  /// (when the episode ends, the final one, for bootstrapping) and the risk vector. Buffers of the
  /// wrong size give StepStatus::kBadBufferSize; a non-finite action kInvalidAction.
  virtual StepResult step(std::span<const double> action, std::span<double> observation,
                          std::span<double> risk) = 0;
  /// Writes the task metrics of the last step (spec().metric_names, e.g. |d| for lane keeping) into
  /// `values` (size metric_names.size()); for logging and evaluation, never for the policy.
  virtual void task_metrics(std::span<double> values) const { (void)values; }
};

/// Steps many environments of one spec together, resetting each when its episode ends.
///
/// Each environment draws its reset seeds from its own stream Rng(seed, index), so a batch's results
/// depend only on the seed, never on how it is split over threads. Buffers are preallocated,
/// row-major: observations()[i * observation_dim + k].
class VectorEnv {
 public:
  /// Takes the environments (same spec for all) and resets them all with streams of `seed`.
  VectorEnv(std::vector<std::unique_ptr<Env>> envs, std::uint64_t seed);
  /// Takes the environments and each one's stream of reset seeds (e.g. Rng(seed + i), as Gymnasium's
  /// vector environments seed theirs); throws std::invalid_argument unless there is one per environment.
  VectorEnv(std::vector<std::unique_ptr<Env>> envs, std::vector<Rng> reset_streams);

  /// Number of environments.
  std::size_t size() const { return envs_.size(); }
  /// The common spec.
  const EnvSpec& spec() const { return envs_.front()->spec(); }
  /// Environment i (for task-specific inspection).
  Env& env(std::size_t i) { return *envs_[i]; }

  /// Steps every environment with its row of `actions` (size() x action_dim). Ended episodes are
  /// reset at once: observations() then holds the new episode's first observation and
  /// final_observations() the ended episode's last one.
  void step(std::span<const double> actions);

  /// Current observations, size() x observation_dim.
  std::span<const double> observations() const { return observations_; }
  /// Last observation of the episodes that ended in the last step (rows of others are stale).
  std::span<const double> final_observations() const { return final_observations_; }
  /// Risk vectors of the last step, size() x risk_dim.
  std::span<const double> risks() const { return risks_; }
  /// Rewards of the last step.
  std::span<const double> rewards() const { return rewards_; }
  /// Results (reward, terminated, truncated, status) of the last step.
  std::span<const StepResult> results() const { return results_; }

 private:
  void start();  // checks the environments and streams, sizes the buffers, resets every environment

  std::vector<std::unique_ptr<Env>> envs_;
  std::vector<Rng> reset_streams_;
  std::vector<double> observations_, final_observations_, risks_, rewards_;
  std::vector<StepResult> results_;
};

}  // namespace kerb::sim
