#include "kerb/sim/rollout.hpp"

#include <stdexcept>
#include <string>

namespace kerb::sim {
namespace {
void check_size(const char* what, std::size_t given, std::size_t spec) {
  if (given != spec)
    throw std::invalid_argument(std::string("Rollout: the ") + what + " buffer has " + std::to_string(given) +
                                " entries, the environment's spec " + std::to_string(spec));
}
}  // namespace

Rollout::Rollout(Env& env, RolloutOptions options) : env_(&env), options_(options) {
  const EnvSpec& s = env.spec();
  own_.assign(s.observation_dim() + s.action_dim() + s.risk_dim(), 0.0);
  const std::span<double> all(own_);
  observation_ = all.first(s.observation_dim());
  action_ = all.subspan(s.observation_dim(), s.action_dim());
  risk_ = all.last(s.risk_dim());
  last_ = RolloutStep{0, observation_, action_, risk_, StepResult{}};
}

Rollout::Rollout(Env& env, std::span<double> observation, std::span<double> action, std::span<double> risk,
                 RolloutOptions options)
    : env_(&env), observation_(observation), action_(action), risk_(risk), options_(options) {
  const EnvSpec& s = env.spec();
  check_size("observation", observation.size(), s.observation_dim());
  check_size("action", action.size(), s.action_dim());
  check_size("risk", risk.size(), s.risk_dim());
  last_ = RolloutStep{0, observation_, action_, risk_, StepResult{}};
}

void Rollout::reset(std::uint64_t seed) {
  env_->reset(seed, observation_);
  start();
}

void Rollout::start_from_current_state() {
  start();
}

void Rollout::start() {
  result_ = RolloutResult{0, 0.0, RolloutEnd::kRunning, StepStatus::kOk};
  last_.index = 0;
  last_.result = StepResult{};
}

}  // namespace kerb::sim
