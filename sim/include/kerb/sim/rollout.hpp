// One episode of a policy on an environment: the rollout loop every evaluation, video, probe and study
// of kerb runs (reset with a seed, or start from the environment's current state; then policy, step,
// hook until the episode ends, the hook stops it, a step cap is reached or the environment refuses a
// step). Buffers are allocated once (or are the caller's): a step never allocates.
#pragma once

#include <concepts>
#include <cstdint>
#include <span>
#include <type_traits>
#include <utility>
#include <vector>

#include "kerb/sim/env.hpp"

namespace kerb::sim {

/// Why a rollout's episode is over (or that it is not).
enum class RolloutEnd : std::uint8_t {
  kNotStarted = 0,  ///< neither reset() nor start_from_current_state() has been called
  kRunning = 1,     ///< the episode goes on
  kTerminated = 2,  ///< the environment ended it (StepResult::terminated)
  kTruncated = 3,   ///< the environment's time limit cut it (StepResult::truncated, not terminated)
  kStepCap = 4,     ///< RolloutOptions::max_steps steps were taken
  kStopped = 5,     ///< the hook returned RolloutControl::kStop
  kFailed = 6,      ///< the environment refused a step (status not kOk; RolloutResult::status says why)
};

/// What a hook returns to go on or stop the episode after the step it was shown (a hook may also
/// return nothing: it never stops the episode).
enum class RolloutControl : std::uint8_t {
  kContinue = 0,  ///< take the next step
  kStop = 1,      ///< end the episode here (RolloutEnd::kStopped unless the step ended it anyway)
};

/// A rollout's limits.
struct RolloutOptions {
  int max_steps = 0;  ///< step cap: the episode ends after this many steps (<= 0: none; for an
                      ///< environment without a time limit)
};

/// One step as the hook sees it. The spans are the rollout's buffers: valid until the next step.
struct RolloutStep {
  int index = 0;                        ///< the step's number in the episode, from 0
  std::span<const double> observation;  ///< the observation after the step (the last one when it ended)
  std::span<const double> action;       ///< the action the policy wrote (the environment clips it)
  std::span<const double> risk;         ///< the step's risk vector, one entry per constraint
  StepResult result;                    ///< reward, terminated, truncated, status
};

/// The episode so far (its outcome once it is over).
struct RolloutResult {
  int steps = 0;                             ///< steps carried out (a refused one is not counted)
  double episode_return = 0.0;               ///< undiscounted sum of the steps' rewards, in step order
  RolloutEnd end = RolloutEnd::kNotStarted;  ///< why it is over, or kRunning
  StepStatus status = StepStatus::kOk;       ///< the refused step's status when end is kFailed
};

/// A policy: policy(observation, action) writes the action for the observation.
template <class P>
concept RolloutPolicy = std::invocable<P&, std::span<const double>, std::span<double>>;

/// A hook: hook(step) after every step the environment carried out, returning RolloutControl or nothing.
template <class H>
concept RolloutHook = std::invocable<H&, const RolloutStep&> &&
    (std::is_void_v<std::invoke_result_t<H&, const RolloutStep&>> ||
     std::same_as<std::invoke_result_t<H&, const RolloutStep&>, RolloutControl>);

/// Runs episodes of policies on one environment.
///
/// Policies and hooks (RolloutPolicy, RolloutHook) are template parameters: no std::function, no
/// allocation. run() drives a whole episode, step() one step (for episodes that advance in lockstep,
/// as a video's grid of learners).
class Rollout {
 public:
  /// Rolls out on `env` (which must outlive it) in buffers of its own, sized by its spec.
  explicit Rollout(Env& env, RolloutOptions options = {});
  /// Rolls out on `env` in the caller's buffers (their sizes must be the spec's, else
  /// std::invalid_argument): allocates nothing.
  Rollout(Env& env, std::span<double> observation, std::span<double> action, std::span<double> risk,
          RolloutOptions options = {});
  /// Not copyable: a copy would step the same environment in the same buffers.
  Rollout(const Rollout&) = delete;
  /// Not copyable.
  Rollout& operator=(const Rollout&) = delete;
  /// Movable: the buffers (its own or the caller's) stay where they are.
  Rollout(Rollout&&) noexcept = default;
  /// Movable.
  Rollout& operator=(Rollout&&) noexcept = default;

  /// Starts an episode: the environment's reset(seed) writes its first observation.
  void reset(std::uint64_t seed);
  /// Starts an episode from the environment's current state (after its reset_to(), or a copy of an
  /// environment part-way into an episode): the observation buffer must already hold its observation.
  void start_from_current_state();

  /// Takes one step with `policy` unless the episode is over; true when the environment carried it out
  /// (false: the episode was already over, or the environment refused the step, end() == kFailed).
  template <RolloutPolicy Policy>
  bool step(Policy&& policy);

  /// Steps with `policy`, showing `hook` every step, until the episode is over; returns result().
  template <RolloutPolicy Policy, RolloutHook Hook>
  RolloutResult run(Policy&& policy, Hook&& hook);
  /// Runs the episode to its end without a hook.
  template <RolloutPolicy Policy>
  RolloutResult run(Policy&& policy) {
    return run(std::forward<Policy>(policy), [](const RolloutStep&) {});
  }
  /// reset(seed), then run(policy, hook).
  template <RolloutPolicy Policy, RolloutHook Hook>
  RolloutResult run(std::uint64_t seed, Policy&& policy, Hook&& hook) {
    reset(seed);
    return run(std::forward<Policy>(policy), std::forward<Hook>(hook));
  }
  /// reset(seed), then run(policy).
  template <RolloutPolicy Policy>
  RolloutResult run(std::uint64_t seed, Policy&& policy) {
    reset(seed);
    return run(std::forward<Policy>(policy));
  }

  /// The episode so far, or its outcome.
  const RolloutResult& result() const { return result_; }
  /// Why the episode is over (kRunning while it goes on).
  RolloutEnd end() const { return result_.end; }
  /// True once the episode is over (or before it has begun).
  bool done() const { return result_.end != RolloutEnd::kRunning; }
  /// The last step carried out (or refused: then only its result is new).
  const RolloutStep& last() const { return last_; }
  /// The environment.
  Env& env() const { return *env_; }
  /// The current observation (the policy's input for the next step).
  std::span<double> observation() const { return observation_; }
  /// The last action.
  std::span<const double> action() const { return action_; }
  /// The last step's risk vector.
  std::span<const double> risk() const { return risk_; }

 private:
  void start();  // a fresh episode's result and step counter

  Env* env_;
  std::vector<double> own_;  // the buffers when the caller gives none (observation, action, risk)
  std::span<double> observation_, action_, risk_;
  RolloutOptions options_;
  RolloutResult result_;
  RolloutStep last_;
};

template <RolloutPolicy Policy>
bool Rollout::step(Policy&& policy) {
  if (done()) return false;
  policy(std::span<const double>(observation_), action_);
  const StepResult r = env_->step(action_, observation_, risk_);
  last_.result = r;
  if (r.status != StepStatus::kOk) {
    result_.end = RolloutEnd::kFailed;
    result_.status = r.status;
    return false;
  }
  last_.index = result_.steps++;
  result_.episode_return += r.reward;
  if (r.terminated) {
    result_.end = RolloutEnd::kTerminated;
  } else if (r.truncated) {
    result_.end = RolloutEnd::kTruncated;
  } else if (options_.max_steps > 0 && result_.steps >= options_.max_steps) {
    result_.end = RolloutEnd::kStepCap;
  }
  return true;
}

template <RolloutPolicy Policy, RolloutHook Hook>
RolloutResult Rollout::run(Policy&& policy, Hook&& hook) {
  using Returned = std::invoke_result_t<Hook&, const RolloutStep&>;
  while (step(policy)) {
    if constexpr (std::is_same_v<Returned, RolloutControl>) {
      if (hook(std::as_const(last_)) == RolloutControl::kStop && !done()) result_.end = RolloutEnd::kStopped;
    } else {
      hook(std::as_const(last_));
    }
  }
  return result_;
}

}  // namespace kerb::sim
