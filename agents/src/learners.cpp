#include "kerb/agents/learners.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <exception>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "kerb/sim/rollout.hpp"

namespace kerb::agents {

ParallelLearners::ParallelLearners(std::vector<std::unique_ptr<sim::Env>> envs, std::uint64_t seed,
                                   Eigen::Index steps_per_iteration, StartReplay replay,
                                   std::vector<std::unique_ptr<sim::Env>> probe_envs)
    : steps_(steps_per_iteration), replay_(replay) {
  if (envs.empty()) throw std::invalid_argument("ParallelLearners: needs at least one learner");
  if (steps_per_iteration < 1)
    throw std::invalid_argument("ParallelLearners: steps per iteration must be >= 1");
  if (!(replay.fraction >= 0.0 && replay.fraction < 1.0))
    throw std::invalid_argument("ParallelLearners: the replay fraction must be in [0, 1), got " +
                                std::to_string(replay.fraction));
  if (replay.capacity < 1)
    throw std::invalid_argument("ParallelLearners: the replay capacity must be >= 1, got " +
                                std::to_string(replay.capacity));
  const bool probing = replay.probes_mean_action();
  if (probing && probe_envs.size() != envs.size())
    throw std::invalid_argument("ParallelLearners: a replay of the mean action's risky starts needs one probe "
                                "environment per learner (" + std::to_string(envs.size()) + "), got " +
                                std::to_string(probe_envs.size()));
  if (!probing && !probe_envs.empty())
    throw std::invalid_argument("ParallelLearners: probe environments are only for a replay of the mean "
                                "action's risky starts");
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
    if (probing) {
      if (!probe_envs[i]) throw std::invalid_argument("ParallelLearners: a probe environment is null");
      const sim::EnvSpec& p = probe_envs[i]->spec();
      if (p.observation_dim() != s.observation_dim() || p.action_dim() != s.action_dim() ||
          p.risk_dim() != s.risk_dim())
        throw std::invalid_argument("ParallelLearners: the probe environments must share the learners' spec");
    }
    // Room for a whole episode's actions (more is made between iterations if an episode outlasts it).
    const Eigen::Index capacity = std::max<Eigen::Index>(s.max_episode_steps, 0) + steps_per_iteration;
    Learner l{std::move(envs[i]),          sim::Rng(seed, 2 * i),    sim::Rng(seed, 2 * i + 1),
              Eigen::VectorXd(obs_dim),    EpisodeStats{},           PolicyWorkspace{},
              Eigen::MatrixXd(obs_dim, 1), Eigen::VectorXd(act_dim), Eigen::VectorXd(risk_dim),
              0,                           Eigen::MatrixXd(act_dim, capacity),
              std::vector<std::uint64_t>(replay.fraction > 0.0 ? static_cast<std::size_t>(replay.capacity) : 0),
              0,                           0,
              probing ? std::move(probe_envs[i]) : nullptr,
              Eigen::VectorXd(probing ? obs_dim : 0),
              Eigen::VectorXd(probing ? risk_dim : 0)};
    l.episode_seed = l.episodes.next_u64();
    l.running.start_seed = l.episode_seed;
    l.env->reset(l.episode_seed, {l.observation.data(), static_cast<std::size_t>(obs_dim)});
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
    set.replayed.assign(static_cast<std::size_t>(steps_), 0);
    set.finished.reserve(static_cast<std::size_t>(steps_));  // at most one episode ends per step
  }
}

namespace {
// Bytes of the messages between the ranks of a run (set_collective): reals and words as their bits,
// so that every rank's copy is exact.
struct Bytes {
  std::string text;
  void put(const void* data, std::size_t bytes) {
    if (bytes > 0) text.append(static_cast<const char*>(data), bytes);  // an empty vector's data() may be null
  }
  void put_u64(std::uint64_t v) { put(&v, sizeof v); }
  void put_string(const std::string& s) {
    put_u64(s.size());
    text += s;
  }
  template <class M>
  void put_reals(const M& m) {
    put(m.data(), static_cast<std::size_t>(m.size()) * sizeof(double));
  }
};

class ByteReader {
 public:
  explicit ByteReader(const std::string& text) : text_(text) {}
  void get(void* data, std::size_t bytes) {
    if (bytes > text_.size() - at_) throw std::runtime_error("ParallelLearners: a rank's message is cut short");
    if (bytes == 0) return;  // an empty vector's data() may be null
    std::memcpy(data, text_.data() + at_, bytes);
    at_ += bytes;
  }
  std::uint64_t u64() {
    std::uint64_t v = 0;
    get(&v, sizeof v);
    return v;
  }
  std::string string() {
    const std::uint64_t n = u64();
    if (n > text_.size() - at_) throw std::runtime_error("ParallelLearners: a rank's message is cut short");
    std::string s = text_.substr(at_, n);
    at_ += n;
    return s;
  }
  template <class M>
  void reals(M& m) {
    get(m.data(), static_cast<std::size_t>(m.size()) * sizeof(double));
  }
  void expect_end() const {
    if (at_ != text_.size()) throw std::runtime_error("ParallelLearners: a rank's message is longer than its learners");
  }

 private:
  const std::string& text_;
  std::size_t at_ = 0;
};

// Every part of a sample set whose size is the same on every rank, in the order the ranks exchange
// them: part(pointer, bytes). The one list of what travels; the finished episodes follow.
template <class Set, class Part>
void for_each_part(Set& s, Part&& part) {
  auto reals = [&part](auto& m) { part(m.data(), static_cast<std::size_t>(m.size()) * sizeof(double)); };
  reals(s.observations);
  reals(s.raw_observations);
  reals(s.actions);
  reals(s.log_probs);
  reals(s.old_mean);
  reals(s.old_std);
  reals(s.rewards);
  reals(s.risks);
  reals(s.final_observations);
  reals(s.cut_observation);
  part(s.ends.data(), s.ends.size() * sizeof(StepEnd));
  part(s.statuses.data(), s.statuses.size() * sizeof(sim::StepStatus));
  part(s.replayed.data(), s.replayed.size());
}
static_assert(std::is_trivially_copyable_v<EpisodeStats>);

// A learner's sample set (sizes are the same on every rank: only the episodes' count travels).
void encode_set(const SampleSet& s, Bytes& out) {
  for_each_part(s, [&out](const void* data, std::size_t bytes) { out.put(data, bytes); });
  out.put_u64(s.finished.size());
  out.put(s.finished.data(), s.finished.size() * sizeof(EpisodeStats));
}

void decode_set(ByteReader& in, SampleSet& s) {
  for_each_part(s, [&in](void* data, std::size_t bytes) { in.get(data, bytes); });
  const std::uint64_t episodes = in.u64();
  if (episodes > s.ends.size()) throw std::runtime_error("ParallelLearners: a rank's message holds too many episodes");
  s.finished.resize(static_cast<std::size_t>(episodes));
  in.get(s.finished.data(), s.finished.size() * sizeof(EpisodeStats));
}

// `raw` as the policy sees it: normalized by `normalizer` when there is one.
void normalize_into(const RunningNormalizer* normalizer, const Eigen::VectorXd& raw, Eigen::Ref<Eigen::VectorXd> out) {
  if (normalizer) {
    normalizer->normalize(raw, out);
  } else {
    out = raw;
  }
}

// The k-th oldest of the risky starts a learner remembers (a ring: once full, the oldest is where the
// next one goes).
template <class L>
std::uint64_t risky_start(const L& l, std::size_t k) {
  const std::size_t oldest = l.risky_count < l.risky.size() ? 0 : l.risky_next;
  return l.risky[(oldest + k) % l.risky.size()];
}
}  // namespace

void ParallelLearners::collect(const GaussianPolicy& policy, const RunningNormalizer* normalizer,
                               ThreadPool& pool) {
  if (policy.observation_dim() != static_cast<Eigen::Index>(spec().observation_dim()) ||
      policy.action_dim() != static_cast<Eigen::Index>(spec().action_dim())) {
    throw std::invalid_argument(
        "ParallelLearners::collect: the policy's sizes do not match the environments'");
  }
  if (!collective_) {
    pool.parallel_for(learners_.size(), [&](std::size_t i) { collect_one(i, policy, normalizer); });
    return;
  }
  // This rank's share, then every rank's sample sets (an error travels in its rank's message, so that
  // every rank throws it instead of waiting for the others).
  // (Not a structured binding: clang before 16 cannot capture one in the lambda, and the fuzzing
  // build uses clang.)
  const std::pair<std::size_t, std::size_t> range = collective_->share(learners_.size(), collective_->rank());
  const std::size_t first = range.first, end = range.second;
  std::string error;
  try {
    pool.parallel_for(end - first, [&](std::size_t k) { collect_one(first + k, policy, normalizer); });
  } catch (const std::exception& e) {
    error = e.what();
    if (error.empty()) error = "a learner failed";
  }
  Bytes mine;
  mine.put_string(error);
  if (error.empty())
    for (std::size_t i = first; i < end; ++i) encode_set(sets_[i], mine);
  const std::vector<std::string> parts = collective_->all_gather(mine.text);
  for (int r = 0; r < collective_->size(); ++r) {
    ByteReader in(parts[static_cast<std::size_t>(r)]);
    if (const std::string e = in.string(); !e.empty()) throw std::runtime_error(e);
  }
  for (int r = 0; r < collective_->size(); ++r) {
    if (r == collective_->rank()) continue;
    ByteReader in(parts[static_cast<std::size_t>(r)]);
    in.string();
    const auto [b, e] = collective_->share(learners_.size(), r);
    for (std::size_t i = b; i < e; ++i) decode_set(in, sets_[i]);
    in.expect_end();
  }
}

std::vector<std::uint64_t> ParallelLearners::risky_starts(std::size_t i) const {
  const Learner& l = learners_.at(i);
  std::vector<std::uint64_t> out;
  out.reserve(l.risky_count);
  for (std::size_t k = 0; k < l.risky_count; ++k) out.push_back(risky_start(l, k));
  return out;
}

void ParallelLearners::next_start(Learner& l) {
  l.running = EpisodeStats{};
  if (replay_.fraction > 0.0 && l.risky_count > 0 && l.episodes.uniform() < replay_.fraction) {
    const auto k = static_cast<std::size_t>(l.episodes.uniform() * static_cast<double>(l.risky_count));
    l.episode_seed = risky_start(l, std::min(k, l.risky_count - 1));
    l.running.replayed = true;
  } else {
    l.episode_seed = l.episodes.next_u64();
  }
  l.running.start_seed = l.episode_seed;
}

bool ParallelLearners::start_is_risky(Learner& l, const GaussianPolicy& policy, const RunningNormalizer* normalizer) {
  if (replay_.source == ReplaySource::kLearners) return l.running.risk > 0.0;
  // The mean action from the episode's start, to its end or its first risk (an evaluation's rollout,
  // in the probe, stepping in the learner's probe buffers and its action vector).
  const auto obs_dim = static_cast<std::size_t>(l.probe_observation.size());
  const auto act_dim = static_cast<std::size_t>(l.step_action.size());
  // An environment without a time limit still ends the probe (it is not the run's episode).
  constexpr int kProbeStepCap = 1 << 20;
  const int limit = l.probe->spec().max_episode_steps > 0 ? l.probe->spec().max_episode_steps : kProbeStepCap;
  sim::Rollout probe(*l.probe, {l.probe_observation.data(), obs_dim}, {l.step_action.data(), act_dim},
                     {l.probe_risk.data(), static_cast<std::size_t>(l.probe_risk.size())}, {limit});
  double risk = 0.0;
  probe.run(
      l.episode_seed,
      [&](std::span<const double>, std::span<double>) {
        normalize_into(normalizer, l.probe_observation, l.state.col(0));
        l.step_action = policy.mean_action(l.state, l.workspace).col(0);
      },
      [&](const sim::RolloutStep&) {
        risk += l.probe_risk.sum();
        return risk > 0.0 ? sim::RolloutControl::kStop : sim::RolloutControl::kContinue;
      });
  return risk > 0.0;
}

void ParallelLearners::collect_one(std::size_t i, const GaussianPolicy& policy,
                                   const RunningNormalizer* normalizer) {
  Learner& l = learners_[i];
  SampleSet& set = sets_[i];
  set.finished.clear();
  const auto obs_dim = static_cast<std::size_t>(l.observation.size());
  const auto act_dim = static_cast<std::size_t>(l.step_action.size());
  const auto risk_dim = static_cast<std::size_t>(l.risk.size());
  if (l.episode_actions.cols() < l.running.length + steps_)  // an episode longer than its time limit
    l.episode_actions.conservativeResize(Eigen::NoChange, 2 * (l.running.length + steps_));
  for (Eigen::Index t = 0; t < steps_; ++t) {
    set.raw_observations.col(t) = l.observation;
    normalize_into(normalizer, l.observation, l.state.col(0));
    set.observations.col(t) = l.state.col(0);
    const Eigen::MatrixXd& action = policy.sample(l.state, l.actions, l.workspace);
    set.actions.col(t) = action.col(0);
    set.old_mean.col(t) = l.workspace.mean.col(0);
    set.old_std.col(t) = l.workspace.stddev.col(0);
    l.step_action = action.col(0);
    set.log_probs(t) = policy.log_prob(l.state, action, l.workspace)(0);
    l.episode_actions.col(l.running.length) = l.step_action;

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
      normalize_into(normalizer, l.observation, set.final_observations.col(t));
    }
    set.ends[static_cast<std::size_t>(t)] = end;
    set.replayed[static_cast<std::size_t>(t)] = l.running.replayed ? 1 : 0;
    if (end != StepEnd::kContinues) {
      l.running.truncated = end == StepEnd::kTruncated;
      set.finished.push_back(l.running);
      if (!l.risky.empty() && start_is_risky(l, policy, normalizer)) {  // remember it (a replayed one again)
        l.risky[l.risky_next] = l.episode_seed;
        l.risky_next = (l.risky_next + 1) % l.risky.size();
        l.risky_count = std::min(l.risky_count + 1, l.risky.size());
      }
      next_start(l);
      l.env->reset(l.episode_seed, {l.observation.data(), obs_dim});
    }
  }
  normalize_into(normalizer, l.observation, set.cut_observation);
}

void ParallelLearners::save_learner(std::size_t i, StateWriter& out) const {
  const Learner& l = learners_[i];
  const std::string key = "learner." + std::to_string(i) + ".";
  out.stream(key + "action_stream", l.actions);
  out.stream(key + "episode_stream", l.episodes);
  out.words(key + "episode_seed", {l.episode_seed});
  out.reals(key + "episode_sums", Eigen::Vector2d(l.running.episode_return, l.running.risk));
  out.integers(key + "episode_counts", {l.running.violations, l.running.length});
  const auto length = static_cast<Eigen::Index>(l.running.length);
  out.reals(key + "episode_actions", l.episode_actions.leftCols(length).reshaped());
  out.reals(key + "observation", l.observation);
  if (!l.risky.empty()) {  // only with a StartReplay, so other runs' states are unchanged
    out.words(key + "risky_starts", risky_starts(i));
    out.integers(key + "episode_replayed", {l.running.replayed ? 1 : 0});
  }
}

void ParallelLearners::save_state(StateWriter& out) const {
  out.integers("learners", {static_cast<std::int64_t>(learners_.size())});
  if (!collective_) {
    for (std::size_t i = 0; i < learners_.size(); ++i) save_learner(i, out);
    return;
  }
  // Each rank's learners' entries, in rank order: the entries of one process, in its order.
  NamedWords entries;
  StateWriter mine(entries);
  const auto [first, end] = collective_->share(learners_.size(), collective_->rank());
  for (std::size_t i = first; i < end; ++i) save_learner(i, mine);
  Bytes bytes;
  bytes.put_u64(entries.size());
  for (const auto& [name, words] : entries) {
    bytes.put_string(name);
    bytes.put_u64(words.size());
    bytes.put(words.data(), words.size() * sizeof(std::uint64_t));
  }
  for (const std::string& part : collective_->all_gather(bytes.text)) {
    ByteReader in(part);
    for (std::uint64_t n = in.u64(); n > 0; --n) {
      std::string name = in.string();
      const std::uint64_t count = in.u64();
      if (count > part.size() / sizeof(std::uint64_t)) throw std::runtime_error("ParallelLearners: a rank's message is cut short");
      std::vector<std::uint64_t> words(static_cast<std::size_t>(count));
      in.get(words.data(), words.size() * sizeof(std::uint64_t));
      out.words(std::move(name), std::move(words));
    }
    in.expect_end();
  }
}

void ParallelLearners::restore_state(StateReader& in) {
  const std::int64_t count = in.integers("learners", 1)[0];
  if (count != static_cast<std::int64_t>(learners_.size()))
    throw std::invalid_argument("training state entry 'learners': " + std::to_string(count) + " learners, this run has " +
                                std::to_string(learners_.size()) + " (train.learners)");
  for (std::size_t i = 0; i < learners_.size(); ++i) {
    Learner& l = learners_[i];
    const std::string key = "learner." + std::to_string(i) + ".";
    const auto obs_dim = static_cast<std::size_t>(l.observation.size());
    const auto act_dim = l.step_action.size();
    in.stream(key + "action_stream", l.actions);
    in.stream(key + "episode_stream", l.episodes);
    l.episode_seed = in.words(key + "episode_seed", 1)[0];
    const Eigen::VectorXd sums = in.reals(key + "episode_sums", 2);
    const std::vector<std::int64_t> counts = in.integers(key + "episode_counts", 2);
    if (counts[0] < 0 || counts[1] < 0 || counts[0] > counts[1] || counts[1] > (std::int64_t{1} << 30))
      throw std::invalid_argument("training state entry '" + key + "episode_counts': " + std::to_string(counts[0]) +
                                  " violations in " + std::to_string(counts[1]) + " steps");
    const auto length = static_cast<Eigen::Index>(counts[1]);
    const Eigen::VectorXd actions = in.reals(key + "episode_actions", length * act_dim);
    const Eigen::VectorXd observation = in.reals(key + "observation", static_cast<std::int64_t>(obs_dim));
    // The episode again, from its seed and actions.
    l.env->reset(l.episode_seed, {l.observation.data(), obs_dim});
    if (l.episode_actions.cols() < length + steps_)
      l.episode_actions.resize(Eigen::NoChange, std::max(l.episode_actions.cols(), length + steps_));
    l.episode_actions.leftCols(length) = actions.reshaped(act_dim, length);
    for (Eigen::Index k = 0; k < length; ++k) {
      l.step_action = l.episode_actions.col(k);
      const sim::StepResult r = l.env->step({l.step_action.data(), static_cast<std::size_t>(act_dim)},
                                            {l.observation.data(), obs_dim},
                                            {l.risk.data(), static_cast<std::size_t>(l.risk.size())});
      if (r.status != sim::StepStatus::kOk || r.terminated || r.truncated)
        throw std::invalid_argument("training state of learner " + std::to_string(i) + ": replaying its episode (seed " +
                                    std::to_string(l.episode_seed) + ") ended or failed at step " + std::to_string(k + 1) +
                                    " of " + std::to_string(length));
    }
    for (std::size_t k = 0; k < obs_dim; ++k) {
      const auto e = static_cast<Eigen::Index>(k);
      if (std::bit_cast<std::uint64_t>(l.observation(e)) != std::bit_cast<std::uint64_t>(observation(e)))
        throw std::invalid_argument("training state entry '" + key + "observation': replaying the episode's " +
                                    std::to_string(length) + " actions does not reach it (entry " + std::to_string(k) +
                                    ": " + std::to_string(l.observation(e)) + ", saved " + std::to_string(observation(e)) +
                                    "); the environment differs from the run's");
    }
    l.running = EpisodeStats{};
    l.running.start_seed = l.episode_seed;
    l.running.episode_return = sums(0);
    l.running.risk = sums(1);
    l.running.violations = static_cast<int>(counts[0]);
    l.running.length = static_cast<int>(counts[1]);
    if (!l.risky.empty()) {
      const std::vector<std::uint64_t> risky = in.words(key + "risky_starts");
      if (risky.size() > l.risky.size())
        throw std::invalid_argument("training state entry '" + key + "risky_starts': " + std::to_string(risky.size()) +
                                    " starts, this run remembers " + std::to_string(l.risky.size()) +
                                    " (train.start_replay_capacity)");
      const std::int64_t replayed = in.integers(key + "episode_replayed", 1)[0];
      if (replayed != 0 && replayed != 1)
        throw std::invalid_argument("training state entry '" + key + "episode_replayed': " + std::to_string(replayed) +
                                    ", expected 0 or 1");
      std::copy(risky.begin(), risky.end(), l.risky.begin());
      l.risky_count = risky.size();
      l.risky_next = risky.size() % l.risky.size();
      l.running.replayed = replayed == 1;
    }
  }
}

}  // namespace kerb::agents
