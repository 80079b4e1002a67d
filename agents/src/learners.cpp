#include "kerb/agents/learners.hpp"

#include <stdexcept>

namespace kerb::agents {

ParallelLearners::ParallelLearners(std::vector<std::unique_ptr<sim::Env>> envs, std::uint64_t seed,
                                   Eigen::Index steps_per_iteration)
    : steps_(steps_per_iteration) {
  if (envs.empty()) throw std::invalid_argument("ParallelLearners: needs at least one learner");
  if (steps_per_iteration < 1)
    throw std::invalid_argument("ParallelLearners: steps per iteration must be >= 1");
  const sim::EnvSpec& first = envs.front() ? envs.front()->spec() : throw std::invalid_argument("null env");
  const auto obs_dim = static_cast<Eigen::Index>(first.observation_dim());
  const auto act_dim = static_cast<Eigen::Index>(first.action_dim());
  const auto risk_dim = static_cast<Eigen::Index>(first.risk_dim());
  learners_.reserve(envs.size());
  for (std::size_t i = 0; i < envs.size(); ++i) {
    if (!envs[i]) throw std::invalid_argument("ParallelLearners: an environment is null");
    const sim::EnvSpec& s = envs[i]->spec();
    if (s.observation_dim() != first.observation_dim() || s.action_dim() != first.action_dim() ||
        s.risk_dim() != first.risk_dim()) {
      throw std::invalid_argument("ParallelLearners: all environments must share one spec");
    }
    Learner l{std::move(envs[i]),          sim::Rng(seed, 2 * i),    sim::Rng(seed, 2 * i + 1),
              Eigen::VectorXd(obs_dim),    EpisodeStats{},           PolicyWorkspace{},
              Eigen::MatrixXd(obs_dim, 1), Eigen::VectorXd(act_dim), Eigen::VectorXd(risk_dim)};
    l.env->reset(l.episodes.next_u64(), {l.observation.data(), static_cast<std::size_t>(obs_dim)});
    learners_.push_back(std::move(l));
  }
  sets_.resize(learners_.size());
  for (auto& set : sets_) {
    set.observations.resize(obs_dim, steps_);
    set.raw_observations.resize(obs_dim, steps_);
    set.actions.resize(act_dim, steps_);
    set.log_probs.resize(steps_);
    set.old_mean.resize(act_dim, steps_);
    set.old_std.resize(act_dim, steps_);
    set.rewards.resize(steps_);
    set.risks.resize(risk_dim, steps_);
    set.ends.assign(static_cast<std::size_t>(steps_), StepEnd::kContinues);
    set.final_observations.setZero(obs_dim, steps_);
    set.cut_observation.resize(obs_dim);
    set.statuses.assign(static_cast<std::size_t>(steps_), sim::StepStatus::kOk);
    set.finished.reserve(static_cast<std::size_t>(steps_));  // at most one episode ends per step
  }
}

void ParallelLearners::collect(const GaussianPolicy& policy, const RunningNormalizer* normalizer,
                               ThreadPool& pool) {
  if (policy.observation_dim() != static_cast<Eigen::Index>(spec().observation_dim()) ||
      policy.action_dim() != static_cast<Eigen::Index>(spec().action_dim())) {
    throw std::invalid_argument(
        "ParallelLearners::collect: the policy's sizes do not match the environments'");
  }
  pool.parallel_for(learners_.size(), [&](std::size_t i) { collect_one(i, policy, normalizer); });
}

void ParallelLearners::collect_one(std::size_t i, const GaussianPolicy& policy,
                                   const RunningNormalizer* normalizer) {
  Learner& l = learners_[i];
  SampleSet& set = sets_[i];
  set.finished.clear();
  const auto obs_dim = static_cast<std::size_t>(l.observation.size());
  const auto act_dim = static_cast<std::size_t>(l.step_action.size());
  const auto risk_dim = static_cast<std::size_t>(l.risk.size());
  auto normalized = [&](const Eigen::VectorXd& raw, Eigen::Ref<Eigen::VectorXd> out) {
    if (normalizer) {
      normalizer->normalize(raw, out);
    } else {
      out = raw;
    }
  };
  for (Eigen::Index t = 0; t < steps_; ++t) {
    set.raw_observations.col(t) = l.observation;
    normalized(l.observation, l.state.col(0));
    set.observations.col(t) = l.state.col(0);
    const Eigen::MatrixXd& action = policy.sample(l.state, l.actions, l.workspace);
    set.actions.col(t) = action.col(0);
    set.old_mean.col(t) = l.workspace.mean.col(0);
    set.old_std.col(t) = l.workspace.stddev.col(0);
    l.step_action = action.col(0);
    set.log_probs(t) = policy.log_prob(l.state, action, l.workspace)(0);

    const sim::StepResult r = l.env->step({l.step_action.data(), act_dim}, {l.observation.data(), obs_dim},
                                          {l.risk.data(), risk_dim});
    set.statuses[static_cast<std::size_t>(t)] = r.status;
    set.rewards(t) = r.reward;
    set.risks.col(t) = l.risk;
    l.running.episode_return += r.reward;
    l.running.risk += l.risk.sum();
    l.running.violations += l.risk.sum() > 0.0 ? 1 : 0;
    ++l.running.length;
    StepEnd end = StepEnd::kContinues;
    if (r.terminated) {
      end = StepEnd::kTerminated;
    } else if (r.truncated) {
      end = StepEnd::kTruncated;
      normalized(l.observation, set.final_observations.col(t));
    }
    set.ends[static_cast<std::size_t>(t)] = end;
    if (end != StepEnd::kContinues) {
      l.running.truncated = end == StepEnd::kTruncated;
      set.finished.push_back(l.running);
      l.running = EpisodeStats{};
      l.env->reset(l.episodes.next_u64(), {l.observation.data(), obs_dim});
    }
  }
  normalized(l.observation, set.cut_observation);
}

}  // namespace kerb::agents
