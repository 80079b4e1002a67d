#include "kerb/sim/env.hpp"

#include <stdexcept>
#include <string>

namespace kerb::sim {

namespace {
std::vector<Rng> streams_of(std::uint64_t seed, std::size_t n) {
  std::vector<Rng> streams;
  for (std::size_t i = 0; i < n; ++i) streams.emplace_back(seed, i);
  return streams;
}
}  // namespace

VectorEnv::VectorEnv(std::vector<std::unique_ptr<Env>> envs, std::uint64_t seed) : envs_(std::move(envs)) {
  reset_streams_ = streams_of(seed, envs_.size());
  start();
}

VectorEnv::VectorEnv(std::vector<std::unique_ptr<Env>> envs, std::vector<Rng> reset_streams)
    : envs_(std::move(envs)), reset_streams_(std::move(reset_streams)) {
  start();
}

void VectorEnv::start() {
  if (envs_.empty()) throw std::invalid_argument("VectorEnv: needs at least one environment");
  if (reset_streams_.size() != envs_.size())
    throw std::invalid_argument("VectorEnv: " + std::to_string(reset_streams_.size()) + " reset streams for " +
                                std::to_string(envs_.size()) + " environments");
  for (const auto& e : envs_) {
    if (!e) throw std::invalid_argument("VectorEnv: an environment is null");
  }
  const std::size_t n = envs_.size(), obs = spec().observation_dim(), risk = spec().risk_dim();
  for (const auto& e : envs_) {
    if (e->spec().observation_dim() != obs || e->spec().action_dim() != spec().action_dim() ||
        e->spec().risk_dim() != risk) {
      throw std::invalid_argument("VectorEnv: all environments must share one spec");
    }
  }
  observations_.assign(n * obs, 0.0);
  final_observations_.assign(n * obs, 0.0);
  risks_.assign(n * risk, 0.0);
  rewards_.assign(n, 0.0);
  results_.assign(n, StepResult{});
  for (std::size_t i = 0; i < n; ++i) {
    envs_[i]->reset(reset_streams_[i].next_u64(), std::span(observations_).subspan(i * obs, obs));
  }
}

void VectorEnv::step(std::span<const double> actions) {
  const std::size_t obs = spec().observation_dim(), act = spec().action_dim(), risk = spec().risk_dim();
  if (actions.size() != envs_.size() * act)
    throw std::invalid_argument("VectorEnv::step: wrong action count");
  for (std::size_t i = 0; i < envs_.size(); ++i) {
    const auto observation = std::span(observations_).subspan(i * obs, obs);
    const StepResult r =
        envs_[i]->step(actions.subspan(i * act, act), observation, std::span(risks_).subspan(i * risk, risk));
    results_[i] = r;
    rewards_[i] = r.reward;
    if (r.terminated || r.truncated) {
      std::copy(observation.begin(), observation.end(),
                final_observations_.begin() + static_cast<long>(i * obs));
      envs_[i]->reset(reset_streams_[i].next_u64(), observation);
    }
  }
}

}  // namespace kerb::sim
