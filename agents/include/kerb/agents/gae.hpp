// Generalized advantage estimation (Schulman et al. 2016) over one learner's sample set, for the
// reward and (with its own discount and lambda) for the risk. Episodes may span iteration cuts.
#pragma once

#include <cstdint>
#include <span>

namespace kerb::agents {

/// How a step of a sample set ended.
enum class StepEnd : std::uint8_t {
  kContinues = 0,   ///< the episode goes on at the next step
  kTerminated = 1,  ///< the episode truly ended: nothing after it (no bootstrap)
  kTruncated = 2,   ///< the time limit cut the episode: bootstrap from its final observation's value
};

/// GAE(gamma, lambda) advantages and the matching value targets (advantage + value), in place of
/// `advantages` and `targets` (all spans of the set's length T).
///
/// For step t with reward r_t and value v_t = V(s_t):
///   delta_t = r_t + gamma next_t - v_t, where next_t is v_{t+1} while the episode continues (after
///   the last step: bootstrap_value, the value at the iteration cut), final_values[t] (V of the final
///   observation) if the step was truncated, and 0 if it terminated;
///   A_t = delta_t + gamma lambda A_{t+1}, restarting at every episode end.
/// lambda = 1 with the bootstrap at the cut is the paper's n-step return (docs/paper.md, erratum 3: the
/// bootstrap term carries gamma^n). final_values is read only at truncated steps.
void compute_gae(std::span<const double> rewards, std::span<const double> values,
                 std::span<const StepEnd> ends, std::span<const double> final_values, double bootstrap_value,
                 double gamma, double lambda, std::span<double> advantages, std::span<double> targets);

}  // namespace kerb::agents
