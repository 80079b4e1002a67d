#include "kerb/agents/gae.hpp"

#include <stdexcept>

namespace kerb::agents {

void compute_gae(std::span<const double> rewards, std::span<const double> values,
                 std::span<const StepEnd> ends, std::span<const double> final_values, double bootstrap_value,
                 double gamma, double lambda, std::span<double> advantages, std::span<double> targets) {
  const std::size_t n = rewards.size();
  if (values.size() != n || ends.size() != n || final_values.size() != n || advantages.size() != n ||
      targets.size() != n) {
    throw std::invalid_argument("compute_gae: all spans must have the sample set's length");
  }
  double next_value = bootstrap_value;  // V(s_{t+1}) seen from step t
  double next_advantage = 0.0;          // A_{t+1} while the episode continues
  for (std::size_t k = n; k-- > 0;) {
    double next = next_value;
    double carry = next_advantage;
    if (ends[k] == StepEnd::kTerminated) {
      next = 0.0;
      carry = 0.0;
    } else if (ends[k] == StepEnd::kTruncated) {
      next = final_values[k];
      carry = 0.0;
    }
    const double delta = rewards[k] + gamma * next - values[k];
    advantages[k] = delta + gamma * lambda * carry;
    targets[k] = advantages[k] + values[k];
    next_value = values[k];
    next_advantage = advantages[k];
  }
}

}  // namespace kerb::agents
