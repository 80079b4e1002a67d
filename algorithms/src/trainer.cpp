#include "kerb/algorithms/trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>

#include "kerb/agents/gae.hpp"
#include "kerb/sim/rollout.hpp"

namespace kerb::algorithms {
namespace {

// Stream indices of the trainer's own random streams (learners use 0 .. 2 N - 1).
constexpr std::uint64_t kInitStream = 1u << 20, kCriticStream = kInitStream + 1,
                        kAlgorithmStream = kInitStream + 2, kEvalStream = kInitStream + 3;

std::span<const double> view(const Eigen::VectorXd& v) {
  return {v.data(), static_cast<std::size_t>(v.size())};
}
std::span<double> view(Eigen::VectorXd& v) {
  return {v.data(), static_cast<std::size_t>(v.size())};
}

agents::AdamConfig critic_adam(const TrainerConfig& c) {
  agents::AdamConfig a;
  a.learning_rate = c.critic_learning_rate;
  return a;
}

std::vector<std::unique_ptr<sim::Env>> learner_envs(const EnvFactory& make, int count) {
  std::vector<std::unique_ptr<sim::Env>> envs;
  for (int i = 0; i < count; ++i)
    envs.push_back(make(static_cast<std::size_t>(i), static_cast<std::size_t>(count)));
  return envs;
}

// The learners' probe environments (one per learner, the same as theirs) when the replay of risky starts
// probes the mean action; else none.
std::vector<std::unique_ptr<sim::Env>> probe_envs(const EnvFactory& make, const TrainerConfig& c) {
  if (c.start_replay.probes_mean_action()) return learner_envs(make, c.learners);
  return {};
}

// A risk critic's network: the value critic's, with its own hidden widths when given.
agents::CriticConfig risk_critic_config(const TrainerConfig& c) {
  agents::CriticConfig r = c.critic;
  if (!c.risk_critic_hidden.empty()) r.hidden = c.risk_critic_hidden;
  return r;
}

constexpr double kRiskLimitBound = 1e9;  // |train.risk_limit| and every further risk's limit

// The hidden widths' keys of a network: how many layers, and their common width (default 100).
// get(c) reads the widths, set(c) gives them to write.
template <class C, class Get, class Set>
sim::KeyTable<C>& hidden_keys(sim::KeyTable<C>& keys, const std::string& prefix, const std::string& what, Get get,
                              Set set) {
  return keys
      .integer(
          prefix + "hidden_layers", [get](const C& c) { return static_cast<std::int64_t>(get(c).size()); },
          [set](C& c, std::int64_t layers) {
            std::vector<Eigen::Index>& h = set(c);
            h.assign(static_cast<std::size_t>(layers), h.empty() ? 100 : h.front());
          },
          1, 8, "", what + ": hidden layers, each of hidden_units ELU (paper: 2 x 100)")
      .integer(
          prefix + "hidden_units",
          [get](const C& c) { return static_cast<std::int64_t>(get(c).empty() ? 100 : get(c).front()); },
          [set](C& c, std::int64_t units) {
            for (Eigen::Index& w : set(c)) w = static_cast<Eigen::Index>(units);
          },
          1, 4096, "units", what + ": the width of every hidden layer");
}

const std::vector<std::pair<std::string, agents::Precision>> kPrecisions{{"double", agents::Precision::kDouble},
                                                                          {"float", agents::Precision::kFloat}};

const sim::KeyTable<agents::PolicyConfig>& policy_keys() {
  using C = agents::PolicyConfig;
  static const sim::KeyTable<C> keys = [] {
    sim::KeyTable<C> k;
    k.real("policy.init_std", &C::init_std, 1e-6, 1e6, "action units", "initial std of every action entry")
        .real("policy.std_floor", &C::std_floor, 1e-9, 1e6, "action units",
              "lower bound of the std (below policy.init_std)")
        .real("policy.output_scale", &C::output_scale, 0.0, 1e3, "",
              "output-layer init gain: small, the first policy is near (centre, init_std)")
        .choice("policy.precision", &C::precision, kPrecisions, "arithmetic of the network passes");
    return hidden_keys(
        k, "policy.", "the policy network", [](const C& c) -> const auto& { return c.hidden; },
        [](C& c) -> auto& { return c.hidden; });
  }();
  return keys;
}

const sim::KeyTable<agents::CriticConfig>& critic_keys() {
  using C = agents::CriticConfig;
  static const sim::KeyTable<C> keys = [] {
    sim::KeyTable<C> k;
    k.real("critic.output_scale", &C::output_scale, 0.0, 1e3, "", "output-layer init gain of the critics")
        .choice("critic.precision", &C::precision, kPrecisions, "arithmetic of the critics' network passes");
    return hidden_keys(
        k, "critic.", "the value critic", [](const C& c) -> const auto& { return c.hidden; },
        [](C& c) -> auto& { return c.hidden; });
  }();
  return keys;
}

}  // namespace

sim::KeyDoc further_risk_limit_doc() {
  return {"train.risk_limit_<risk name>", "", sim::range_text(-kRiskLimitBound, kRiskLimitBound), "risk units",
          "the safe limit of a task's further risk, e.g. train.risk_limit_lateral_acceleration (required for each)"};
}

const sim::KeyTable<TrainerConfig>& trainer_keys() {
  using C = TrainerConfig;
  static const sim::KeyTable<C> keys = [] {
    sim::KeyTable<C> k;
    k.integer("train.learners", &C::learners, 1, 1024, "", "parallel car-learners (paper: 4)")
        .integer("train.steps_per_iteration", &C::steps_per_iteration, 1, 1000000, "decisions",
                 "decisions each learner collects per update (paper: 16)")
        .integer("train.iterations_per_epoch", &C::iterations_per_epoch, 1, 1000000, "",
                 "updates per epoch (paper: 25, our reading of its \"25 episodes\")")
        .integer("train.epochs", &C::epochs, 0, 10000000, "", "epochs to train")
        .real("train.gamma", &C::gamma, 1e-6, 1.0, "", "reward discount (paper: 0.95)")
        .real("train.gae_lambda", &C::gae_lambda, 0.0, 1.0, "", "reward GAE lambda (1: the paper's n-step return)")
        .real("train.risk_gamma", &C::risk_gamma, 1e-6, 1.0, "", "risk discount (paper: 0.95)")
        .real("train.risk_gae_lambda", &C::risk_gae_lambda, 0.0, 1.0, "", "risk GAE lambda")
        .real("train.risk_limit", &C::risk_limit, -kRiskLimitBound, kRiskLimitBound, "risk units",
              "the safe limit d on J_risk of the task's first risk (paper: 1 lane keeping, 5 intersection)")
        .real("train.critic_learning_rate", &C::critic_learning_rate, 1e-9, 1.0, "",
              "value and risk critics' Adam step (paper: 1e-3)")
        .integer("train.critic_epochs", &C::critic_epochs, 1, 100000, "", "passes over an update's samples per critic fit")
        .integer("train.critic_minibatch", &C::critic_minibatch, 1, 100000000, "samples", "samples per critic gradient step")
        .flag("train.normalize_observations", &C::normalize_observations,
              "a running observation normalizer (saved with the policy)")
        .integer("train.eval_episodes", &C::eval_episodes, 0, 100000, "episodes",
                 "mean-action evaluation episodes per epoch (fixed starts)")
        .real("train.policy_average_fraction", &C::policy_average_fraction, 0.0, 1.0, "",
              "> 0: the run delivers the mean of the policies at the ends of its last this x epochs (0: the last)")
        .integer("train.seed", &C::seed, 0, std::numeric_limits<std::int64_t>::max(), "",
                 "fixes everything: networks, learners, evaluation")
        .real(
            "train.start_replay_fraction", [](const C& c) { return c.start_replay.fraction; },
            [](C& c, double v) { c.start_replay.fraction = v; }, 0.0, 0.95, "",
            "chance that a learner's episode starts where one of its recent episodes incurred risk (0: off); "
            "J_risk and the learners' statistics leave those episodes out")
        .integer(
            "train.start_replay_capacity", [](const C& c) { return static_cast<std::int64_t>(c.start_replay.capacity); },
            [](C& c, std::int64_t v) { c.start_replay.capacity = static_cast<int>(v); }, 1, 1000000, "starts",
            "risky starts each learner remembers for train.start_replay_fraction (the most recent)")
        .choice(
            "train.start_replay_source", [](const C& c) { return c.start_replay.source; },
            [](C& c, agents::ReplaySource v) { c.start_replay.source = v; },
            std::vector<std::pair<std::string, agents::ReplaySource>>{
                {"learners", agents::ReplaySource::kLearners}, {"mean_action", agents::ReplaySource::kMeanAction}},
            "the risky starts train.start_replay_fraction replays: where the learners' episodes incurred risk, "
            "or where the policy's mean action, rolled out from their starts, does")
        .part(&C::policy, policy_keys())
        .real("policy.mean_range_scale", &C::policy_mean_range_scale, 1.0, 100.0, "",
              "the tanh mean spans this x the action range about its centre (the environment clips actions)")
        .choice("policy.log_prob", &C::policy_clipped_log_prob,
                std::vector<std::pair<std::string, bool>>{{"unclipped", false}, {"clipped", true}},
                "log-probabilities of the unclipped samples or of the clipped actions (Fujita and Maeda 2018)")
        .part(&C::critic, critic_keys());
    // Each risk critic's shape; without these keys, the value critic's.
    return hidden_keys(
        k, "critic.risk_", "each risk critic",
        [](const C& c) -> const auto& { return c.risk_critic_hidden.empty() ? c.critic.hidden : c.risk_critic_hidden; },
        [](C& c) -> auto& {
          if (c.risk_critic_hidden.empty()) c.risk_critic_hidden = c.critic.hidden;
          return c.risk_critic_hidden;
        });
  }();
  return keys;
}

const sim::KeyTable<CheckpointSettings>& checkpoint_keys() {
  static const sim::KeyTable<CheckpointSettings> keys = sim::KeyTable<CheckpointSettings>().integer(
      "train.checkpoint_every", &CheckpointSettings::every, 0, 1000000, "epochs",
      "epochs between checkpoints, where a killed run resumes (0: only the final one and an interruption's)");
  return keys;
}

namespace progress_column {
std::string eval_metric(const std::string& metric) { return "eval_" + metric; }
std::string further_risk_estimate(const std::string& risk) { return further_risk_estimate_prefix + risk; }
std::string further_eval_risk_estimate(const std::string& risk) { return eval_metric(further_risk_estimate(risk)); }
}  // namespace progress_column

std::vector<ProgressColumn> progress_columns(const std::vector<std::string>& metric_names,
                                             const std::vector<std::string>& risk_names) {
  namespace c = progress_column;
  using S = EpochStats;
  auto count = [](std::string name, auto get) {
    return ProgressColumn{std::move(name), [get](const S& s) { return static_cast<double>(get(s)); }, true};
  };
  auto real = [](std::string name, double S::*member) {
    return ProgressColumn{std::move(name), [member](const S& s) { return s.*member; }, false};
  };
  std::vector<ProgressColumn> columns{
      count(c::epoch, [](const S& s) { return s.epoch; }),
      count(c::env_steps, [](const S& s) { return s.env_steps; }),
      count(c::episodes, [](const S& s) { return s.episodes; }),
      real(c::mean_return, &S::mean_return),
      real(c::risk_estimate, &S::risk_estimate),
      count(c::violations, [](const S& s) { return s.violations; }),
      real(c::risk_per_episode, &S::risk_per_episode),
      count(c::successes, [](const S& s) { return s.successes; }),
      real(c::eval_return, &S::eval_return),
      real(c::eval_risk_estimate, &S::eval_risk_estimate),
      real(c::eval_violations, &S::eval_violations),
      real(c::eval_return_se, &S::eval_return_se),
      real(c::eval_success_rate, &S::eval_success_rate),
      real(c::kl, &S::kl),
      real(c::entropy, &S::entropy),
      real(c::value_loss, &S::value_loss),
      real(c::risk_loss, &S::risk_loss),
      real(c::seconds, &S::seconds),
      real(c::steps_per_s, &S::steps_per_second),
  };
  for (std::size_t k = 0; k < metric_names.size(); ++k)  // the task's own columns
    columns.push_back({c::eval_metric(metric_names[k]), [k](const S& s) { return s.eval_metrics.at(k); }, false});
  for (std::size_t k = 1; k < risk_names.size(); ++k) {  // the further constraints' J_risk
    columns.push_back({c::further_risk_estimate(risk_names[k]),
                       [k](const S& s) { return s.extra_risk_estimates.at(k - 1); }, false});
    columns.push_back({c::further_eval_risk_estimate(risk_names[k]),
                       [k](const S& s) { return s.extra_eval_risk_estimates.at(k - 1); }, false});
  }
  return columns;
}

std::vector<IterationColumn> iteration_columns(const UpdateDiagnostics& first) {
  using D = UpdateDiagnostics;
  auto real = [](std::string name, double D::*member) {
    return IterationColumn{std::move(name), [member](std::int64_t, const D& d) { return d.*member; }, false};
  };
  std::vector<IterationColumn> columns{
      {"iteration", [](std::int64_t iteration, const D&) { return static_cast<double>(iteration); }, true},
      real("kl", &D::kl),
      real("entropy", &D::entropy),
      real("surrogate_after", &D::surrogate_after),
      {"policy_changed", [](std::int64_t, const D& d) { return d.policy_changed ? 1.0 : 0.0; }, true},
  };
  const std::size_t count = first.extra.size();
  for (std::size_t k = 0; k < count; ++k) {  // the algorithm's own values, by name
    std::string name = first.extra[k].first;
    columns.push_back({name,
                       [k, count, name](std::int64_t iteration, const D& d) {
                         if (d.extra.size() != count || d.extra[k].first != name)
                           throw std::logic_error("iterations.csv: update " + std::to_string(iteration) +
                                                  " reports other diagnostics than the header names ('" +
                                                  name + "' at place " + std::to_string(k + 1) + " of " +
                                                  std::to_string(count) + ")");
                         return d.extra[k].second;
                       },
                       false});
  }
  return columns;
}

TrainerConfig load_trainer_config(sim::Config& cfg) {
  TrainerConfig c;
  trainer_keys().read(cfg, c);
  // Limits of a task's further risks: train.risk_limit_<risk name> (constraints_of() matches the names).
  const sim::KeyDoc further = further_risk_limit_doc();
  const std::string prefix = "train.risk_limit_";
  for (const std::string& key : cfg.keys_with_prefix(prefix)) {
    c.extra_risk_limits.emplace_back(key.substr(prefix.size()),
                                     cfg.get_double(key, 0.0, -kRiskLimitBound, kRiskLimitBound));
    cfg.annotate(key, sim::key_comment(further.doc, further.unit));
  }
  if (!(c.policy.std_floor < c.policy.init_std)) {
    throw sim::ConfigError("policy.std_floor: must be below policy.init_std");
  }
  return c;
}

agents::GaussianPolicy make_policy(const sim::EnvSpec& spec, const TrainerConfig& config) {
  std::vector<double> low = spec.action_low, high = spec.action_high;
  // At scale 1 the task's bounds as they are (centre -+ half-range could round differently).
  if (config.policy_mean_range_scale != 1.0) {
    for (std::size_t k = 0; k < low.size() && k < high.size(); ++k) {
      const double centre = 0.5 * (low[k] + high[k]), half = 0.5 * (high[k] - low[k]);
      low[k] = centre - config.policy_mean_range_scale * half;
      high[k] = centre + config.policy_mean_range_scale * half;
    }
  }
  agents::PolicyConfig policy = config.policy;
  if (config.policy_clipped_log_prob) {
    policy.clip_low = spec.action_low;
    policy.clip_high = spec.action_high;
  }
  return agents::GaussianPolicy(static_cast<Eigen::Index>(spec.observation_dim()), low, high, policy);
}

Constraints constraints_of(const TrainerConfig& config, const std::vector<std::string>& risk_names) {
  Constraints out;
  if (risk_names.empty()) throw sim::ConfigError("the task has no risk: nothing to constrain");
  out.names = risk_names;
  out.limits.push_back(config.risk_limit);
  for (std::size_t i = 1; i < risk_names.size(); ++i) {
    const auto it = std::find_if(config.extra_risk_limits.begin(), config.extra_risk_limits.end(),
                                 [&](const auto& e) { return e.first == risk_names[i]; });
    if (it == config.extra_risk_limits.end())
      throw sim::ConfigError("train.risk_limit_" + risk_names[i] + ": missing: the task's risk '" + risk_names[i] +
                             "' is a constraint and needs its safe limit");
    out.limits.push_back(it->second);
  }
  for (const auto& [name, limit] : config.extra_risk_limits) {
    if (std::find(risk_names.begin() + 1, risk_names.end(), name) == risk_names.end()) {
      std::string known;
      for (std::size_t i = 1; i < risk_names.size(); ++i) known += (known.empty() ? "" : ", ") + risk_names[i];
      throw sim::ConfigError("train.risk_limit_" + name + ": the task has no further risk '" + name + "' (" +
                             (known.empty() ? std::string("it has one constraint, limited by train.risk_limit")
                                            : "its further risks: " + known) +
                             ")");
    }
  }
  return out;
}

Trainer::Trainer(const TrainerConfig& config, const EnvFactory& make_env,
                 std::unique_ptr<Algorithm> algorithm, int threads)
    : config_((trainer_keys().check(config), config)),
      algorithm_(std::move(algorithm)),
      pool_(threads),
      policy_(make_policy(make_env(0, 1)->spec(), config)),
      averaged_(policy_),
      value_(policy_.observation_dim(), config.critic),
      risk_(policy_.observation_dim(), risk_critic_config(config)),
      value_adam_(value_.param_count(), critic_adam(config)),
      risk_adam_(risk_.param_count(), critic_adam(config)),
      learners_(learner_envs(make_env, config.learners), config.seed, config.steps_per_iteration,
                config.start_replay, probe_envs(make_env, config)),
      eval_env_(
          make_env(static_cast<std::size_t>(config.learners), static_cast<std::size_t>(config.learners))),
      critic_rng_(config.seed, kCriticStream),
      algorithm_rng_(config.seed, kAlgorithmStream),
      eval_rng_(config.seed, kEvalStream) {
  if (!algorithm_) throw std::invalid_argument("Trainer: no algorithm");
  algorithm_->set_thread_pool(&pool_);
  sim::Rng init(config.seed, kInitStream);
  policy_.init(init);
  value_.init(init);
  risk_.init(init);
  // The further constraints' critics after the first's: a task with one risk draws what it always did.
  const std::size_t m = learners_.spec().risk_dim();
  if (m < 1) throw std::invalid_argument("Trainer: the task has no risk");
  for (std::size_t k = 1; k < m; ++k) {
    extra_risks_.emplace_back(policy_.observation_dim(), risk_critic_config(config));
    extra_risks_.back().init(init);
    extra_risk_adams_.emplace_back(extra_risks_.back().param_count(), critic_adam(config));
  }
  pooled_risk_targets_.resize(m);
  if (config.normalize_observations) normalizer_.emplace(policy_.observation_dim());
  batches_.resize(learners_.size());
}

void Trainer::set_initial_policy(const agents::GaussianPolicy& start) {
  if (start.observation_dim() != policy_.observation_dim() || start.action_dim() != policy_.action_dim() ||
      start.config().hidden != policy_.config().hidden || start.action_low() != policy_.action_low() ||
      start.action_high() != policy_.action_high())
    throw std::invalid_argument(
        "the initial policy's sizes, hidden layers or action bounds differ from the task's policy");
  policy_.params() = start.params();
}

Trainer::IterationStats Trainer::iteration() {
  learners_.collect(policy_, normalizer_ ? &*normalizer_ : nullptr, pool_);
  IterationStats stats;
  const auto& sets = learners_.sets();
  const Eigen::Index per_set = config_.steps_per_iteration;
  const auto total = static_cast<Eigen::Index>(sets.size()) * per_set;
  pooled_states_.resize(policy_.observation_dim(), total);
  pooled_value_targets_.resize(total);
  const std::size_t m = 1 + extra_risks_.size();  // constraints
  for (Eigen::VectorXd& t : pooled_risk_targets_) t.resize(total);
  stats.risk_target_sums.assign(m, 0.0);
  auto critic_failed = [&] {
    return std::runtime_error("training stopped: a critic produced a non-finite value (epoch " +
                              std::to_string(epoch_ + 1) + ")");
  };
  agents::MlpWorkspace ws;
  Eigen::VectorXd values, final_values, risk_values, final_risk_values, risks, value_targets, risk_targets;
  for (std::size_t i = 0; i < sets.size(); ++i) {
    const agents::SampleSet& s = sets[i];
    for (const sim::StepStatus status : s.statuses) {
      if (status != sim::StepStatus::kOk) {
        throw std::runtime_error("training stopped: the policy produced a non-finite action (epoch " +
                                 std::to_string(epoch_ + 1) + "); parameters have diverged");
      }
    }
    values = value_.predict(s.observations, ws).row(0).transpose();
    final_values = value_.predict(s.final_observations, ws).row(0).transpose();
    const double cut_value = value_.predict(s.cut_observation, ws)(0, 0);
    if (!values.allFinite() || !std::isfinite(cut_value)) throw critic_failed();
    LearnerBatch& b = batches_[i];
    b.samples = &s;
    b.advantages.resize(per_set);
    b.risk_advantages.resize(m);
    b.risk_estimates.resize(static_cast<Eigen::Index>(m));
    const auto fresh_steps =
        per_set - static_cast<Eigen::Index>(std::count(s.replayed.begin(), s.replayed.end(), char{1}));
    b.risk_samples = fresh_steps > 0 ? fresh_steps : per_set;  // every step replayed: all of them
    stats.risk_samples += b.risk_samples;
    value_targets.resize(per_set);
    risk_targets.resize(per_set);
    agents::compute_gae(view(s.rewards), view(values), s.ends, view(final_values), cut_value, config_.gamma,
                        config_.gae_lambda, view(b.advantages), view(value_targets));
    const auto at = static_cast<Eigen::Index>(i) * per_set;
    pooled_states_.middleCols(at, per_set) = s.observations;
    pooled_value_targets_.segment(at, per_set) = value_targets;
    // Every constraint's risk, with its own critic (constraint 0: the task's own risk).
    for (std::size_t k = 0; k < m; ++k) {
      const agents::Critic& critic = risk_critic(k);
      risk_values = critic.predict(s.observations, ws).row(0).transpose();
      final_risk_values = critic.predict(s.final_observations, ws).row(0).transpose();
      const double cut_risk_value = critic.predict(s.cut_observation, ws)(0, 0);
      if (!risk_values.allFinite() || !std::isfinite(cut_risk_value)) throw critic_failed();
      risks = s.risks.row(static_cast<Eigen::Index>(k)).transpose();
      b.risk_advantages[k].resize(per_set);
      agents::compute_gae(view(risks), view(risk_values), s.ends, view(final_risk_values), cut_risk_value,
                          config_.risk_gamma, config_.risk_gae_lambda, view(b.risk_advantages[k]),
                          view(risk_targets));
      // docs/paper.md, "The risk estimate": J_risk of a set is the mean of its discounted risk-to-go targets,
      // over the steps of episodes from the task's starts (replayed risky starts would inflate it).
      double sum = 0.0;
      if (b.risk_samples == per_set) {
        sum = risk_targets.sum();
      } else {
        for (Eigen::Index t = 0; t < per_set; ++t)
          if (s.replayed[static_cast<std::size_t>(t)] == 0) sum += risk_targets(t);
      }
      b.risk_estimates(static_cast<Eigen::Index>(k)) =
          b.risk_samples == per_set ? risk_targets.mean() : sum / static_cast<double>(b.risk_samples);
      stats.risk_target_sums[k] += sum;
      pooled_risk_targets_[k].segment(at, per_set) = risk_targets;
    }
  }
  stats.samples = total;
  // The critics first (Algorithm 1: value, then risk network), on all samples; the advantages above
  // come from the critics before this fit.
  stats.value_loss = value_.fit(pooled_states_, pooled_value_targets_, value_adam_, config_.critic_epochs,
                                config_.critic_minibatch, critic_rng_);
  for (std::size_t k = 0; k < m; ++k) {  // risk_loss is the first constraint's critic's
    const double loss = risk_critic(k).fit(pooled_states_, pooled_risk_targets_[k], risk_adam(k),
                                           config_.critic_epochs, config_.critic_minibatch, critic_rng_);
    if (k == 0) stats.risk_loss = loss;
  }
  const UpdateDiagnostics d = algorithm_->update(batches_, policy_, algorithm_rng_);
  ++iterations_;
  if (on_iteration_) on_iteration_(iterations_, d);
  stats.kl = d.kl;
  stats.entropy = d.entropy;
  // The normalizer learns from this iteration's raw observations, merged in learner order.
  if (normalizer_) {
    for (const agents::SampleSet& s : sets) normalizer_->update(s.raw_observations);
  }
  env_steps_ += total;
  return stats;
}

void Trainer::evaluate(EpochStats& stats) {
  // The same starts every epoch (a fresh copy of the evaluation stream), so curves compare policies.
  sim::Rng seeds = eval_rng_;
  const sim::EnvSpec& spec = eval_env_->spec();
  Eigen::VectorXd obs(static_cast<Eigen::Index>(spec.observation_dim()));
  Eigen::VectorXd risk(static_cast<Eigen::Index>(spec.risk_dim()));
  Eigen::MatrixXd state(obs.size(), 1);
  Eigen::VectorXd action(static_cast<Eigen::Index>(spec.action_dim()));  // reused: the loop allocates nothing
  agents::PolicyWorkspace ws;
  const std::size_t m = spec.risk_dim();
  std::vector<std::vector<double>> episode_risks(m);  // per constraint, the episode's risks
  std::vector<double> risk_to_go_sums(m, 0.0);
  std::vector<double> info(spec.metric_names.size()), info_sum(spec.metric_names.size(), 0.0);
  double total_return = 0.0, squared_returns = 0.0, violations = 0.0, successes = 0.0;
  std::int64_t steps = 0;
  // The rollout steps in obs, action and risk: the policy below reads and writes them as Eigen vectors.
  sim::Rollout rollout(*eval_env_, view(obs), view(action), view(risk));
  const auto mean_action = [&](std::span<const double>, std::span<double>) {
    if (normalizer_) {
      normalizer_->normalize(obs, state);
    } else {
      state.col(0) = obs;
    }
    action = delivered_policy().mean_action(state, ws).col(0);
  };
  bool episode_violated = false;
  const auto record = [&](const sim::RolloutStep& step) {
    eval_env_->task_metrics(info);
    for (std::size_t k2 = 0; k2 < info.size(); ++k2) info_sum[k2] += info[k2];
    for (std::size_t c = 0; c < m; ++c) episode_risks[c].push_back(step.risk[c]);
    violations += step.risk[0] > 0.0 ? 1.0 : 0.0;
    episode_violated = episode_violated || step.risk[0] > 0.0;
  };
  for (int k = 0; k < config_.eval_episodes; ++k) {
    for (auto& r : episode_risks) r.clear();
    episode_violated = false;
    const sim::RolloutResult episode = rollout.run(seeds.next_u64(), mean_action, record);
    if (episode.end == sim::RolloutEnd::kFailed) {
      throw std::runtime_error(
          "training stopped: the policy's mean action is not finite (evaluation, epoch " +
          std::to_string(epoch_) + ")");
    }
    const double episode_return = episode.episode_return;
    const bool terminated = episode.end == sim::RolloutEnd::kTerminated;
    total_return += episode_return;
    squared_returns += episode_return * episode_return;
    successes += terminated && !episode_violated ? 1.0 : 0.0;  // the learners' definition of a success
    // Discounted risk-to-go at every step of the episode (the risk estimate's definition).
    for (std::size_t c = 0; c < m; ++c) {
      double to_go = 0.0;
      for (std::size_t t = episode_risks[c].size(); t-- > 0;) {
        to_go = episode_risks[c][t] + config_.risk_gamma * to_go;
        risk_to_go_sums[c] += to_go;
      }
    }
    steps += static_cast<std::int64_t>(episode_risks[0].size());
  }
  const double episodes = static_cast<double>(config_.eval_episodes);
  stats.eval_return = episodes > 0 ? total_return / episodes : std::numeric_limits<double>::quiet_NaN();
  for (std::size_t c = 0; c < m; ++c) risk_to_go_sums[c] = steps > 0 ? risk_to_go_sums[c] / static_cast<double>(steps) : 0.0;
  stats.eval_risk_estimate = risk_to_go_sums[0];
  stats.extra_eval_risk_estimates.assign(risk_to_go_sums.begin() + 1, risk_to_go_sums.end());
  stats.eval_violations = episodes > 0 ? violations / episodes : 0.0;
  stats.eval_success_rate = episodes > 0 ? successes / episodes : 0.0;
  if (config_.eval_episodes > 1) {  // sample std of the episode returns / sqrt(n)
    const double mean = total_return / episodes;
    const double variance = std::max(0.0, (squared_returns - episodes * mean * mean) / (episodes - 1.0));
    stats.eval_return_se = std::sqrt(variance / episodes);
  }
  stats.eval_metrics.resize(info_sum.size());
  for (std::size_t k = 0; k < info_sum.size(); ++k) {
    stats.eval_metrics[k] =
        steps > 0 ? info_sum[k] / static_cast<double>(steps) : std::numeric_limits<double>::quiet_NaN();
  }
}

EpochStats Trainer::run_epoch() {
  const auto start = std::chrono::steady_clock::now();
  if (stopped_) {  // after a stop: the stopped epoch goes on
    stopped_ = false;
    --epoch_;
  }
  ++epoch_;
  EpochStats stats;
  stats.epoch = epoch_;
  EpochSums& e = epoch_sums_;  // a resumed run may start part-way into the epoch
  if (e.iterations == 0) {
    e = EpochSums{};
    e.risk_targets.assign(1 + extra_risks_.size(), 0.0);  // per constraint
  }
  for (int it = e.iterations; it < config_.iterations_per_epoch; ++it) {
    bool stop = stop_flag_ && stop_flag_->load(std::memory_order_relaxed);
    if (collective_) stop = collective_->any(stop);  // every rank stops at the same iteration
    if (stop) {
      stopped_ = true;
      return stats;
    }
    const IterationStats s = iteration();
    for (std::size_t k = 0; k < e.risk_targets.size(); ++k) e.risk_targets[k] += s.risk_target_sums[k];
    e.samples += s.samples;
    e.risk_samples += s.risk_samples;
    e.kl += s.kl;
    e.entropy += s.entropy;
    e.value_loss += s.value_loss;
    e.risk_loss += s.risk_loss;
    for (const agents::SampleSet& set : learners_.sets()) {
      for (Eigen::Index t = 0; t < set.size(); ++t)
        e.violations += set.risks(0, t) > 0.0 && set.replayed[static_cast<std::size_t>(t)] == 0 ? 1 : 0;
      for (const agents::EpisodeStats& episode : set.finished) {
        if (episode.replayed) continue;  // the learners' statistics are of the task's starts
        ++e.episodes;
        if (!episode.truncated && episode.violations == 0) ++e.successes;
        e.return_sum += episode.episode_return;
        e.risk_sum += episode.risk;
      }
    }
    e.iterations = it + 1;
  }
  e.iterations = 0;  // the epoch is complete: a checkpoint from here on starts the next one
  const double iterations = config_.iterations_per_epoch;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  stats.env_steps = env_steps_;
  stats.violations = e.violations;
  stats.episodes = e.episodes;
  stats.successes = e.successes;
  stats.mean_return = stats.episodes > 0 ? e.return_sum / stats.episodes : nan;
  stats.risk_per_episode = stats.episodes > 0 ? e.risk_sum / stats.episodes : nan;
  std::vector<double> risk_targets = e.risk_targets;
  for (double& t : risk_targets) t = e.risk_samples > 0 ? t / static_cast<double>(e.risk_samples) : 0.0;
  stats.risk_estimate = risk_targets[0];
  stats.extra_risk_estimates.assign(risk_targets.begin() + 1, risk_targets.end());
  stats.kl = e.kl / iterations;
  stats.entropy = e.entropy / iterations;
  stats.value_loss = e.value_loss / iterations;
  stats.risk_loss = e.risk_loss / iterations;
  // Polyak-Ruppert averaging of the iterates (Polyak and Juditsky 1992; over epochs' ends as in
  // stochastic weight averaging, Izmailov et al. 2018): a running mean, so the mean of n epochs is exact
  // up to rounding whatever n.
  if (epoch_ > config_.epochs - averaged_epochs_wanted()) {
    if (++averaged_epochs_ == 1) {
      averaged_.params() = policy_.params();
    } else {
      averaged_.params() += (policy_.params() - averaged_.params()) / static_cast<double>(averaged_epochs_);
    }
  }
  evaluate(stats);
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats.steps_per_second = stats.seconds > 0 ? static_cast<double>(e.samples) / stats.seconds : 0.0;
  return stats;
}

int Trainer::averaged_epochs_wanted() const {
  return static_cast<int>(std::ceil(config_.policy_average_fraction * config_.epochs - 1e-9));
}

void Trainer::run(const EpochCallback& on_epoch) {
  while (epoch_ < config_.epochs) {  // a resumed run trains the epochs left
    const EpochStats stats = run_epoch();
    if (stopped_) return;
    if (on_epoch) on_epoch(stats, *this);
  }
}

namespace {

// Critic names in checkpoints: "value", then "risk" and "risk_<name>" per further constraint.
std::vector<std::string> critic_names(const std::vector<std::string>& risk_names) {
  std::vector<std::string> names{"value", "risk"};
  for (std::size_t k = 1; k < risk_names.size(); ++k) names.push_back("risk_" + risk_names[k]);
  return names;
}

}  // namespace

agents::Checkpoint Trainer::checkpoint(bool delivered) const {
  agents::Checkpoint c{delivered ? delivered_policy() : policy_, normalizer_, {}, algorithm_->state(), {},
                       agents::kCheckpointFormatVersion};
  const std::vector<std::string> names = critic_names(risk_names());
  c.critics.push_back({names[0], value_});
  for (std::size_t k = 0; k + 1 < names.size(); ++k)
    c.critics.push_back({names[k + 1], risk_critic(k)});
  agents::StateWriter w(c.training_state);
  const EpochSums& e = epoch_sums_;
  w.integers("counters", {epochs_done(), e.iterations, iterations_, env_steps_});
  const bool in_epoch = e.iterations > 0;  // only an epoch in progress has sums
  w.integers("epoch_counts", in_epoch ? std::vector<std::int64_t>{e.samples, e.violations, e.episodes, e.successes}
                                      : std::vector<std::int64_t>{0, 0, 0, 0});
  Eigen::VectorXd sums(6 + static_cast<Eigen::Index>(e.risk_targets.size()));
  sums << e.kl, e.entropy, e.value_loss, e.risk_loss, e.return_sum, e.risk_sum,
      Eigen::Map<const Eigen::VectorXd>(e.risk_targets.data(), static_cast<Eigen::Index>(e.risk_targets.size()));
  w.reals("epoch_sums", in_epoch ? sums : Eigen::VectorXd());
  if (config_.start_replay.fraction > 0.0)  // only then do the risk's steps differ from the samples
    w.integers("epoch_risk_samples", {in_epoch ? e.risk_samples : 0});
  w.integers("averaged_epochs", {averaged_epochs_});  // the delivered policy's running mean, if any
  w.reals("averaged_policy", averaged_epochs_ > 0 ? averaged_.params() : Eigen::VectorXd());
  w.stream("critic_stream", critic_rng_);
  w.stream("algorithm_stream", algorithm_rng_);
  w.stream("eval_stream", eval_rng_);
  w.adam("adam." + names[0], value_adam_);
  for (std::size_t k = 0; k + 1 < names.size(); ++k)
    w.adam("adam." + names[k + 1], risk_adam(k));
  for (auto& [name, words] : algorithm_->resume_state()) w.words("algorithm." + name, std::move(words));
  learners_.save_state(w);
  return c;
}

void Trainer::resume(const agents::Checkpoint& c) {
  if (c.training_state.empty())
    throw std::invalid_argument(
        c.format_version < 3 ? "it has format version " + std::to_string(c.format_version) +
                                   ", which holds no training state (random streams, optimizer moments, the "
                                   "learners' episodes): it cannot be resumed, only evaluated"
                             : std::string("it holds a policy without a training state: it cannot be resumed"));
  // The networks.
  try {
    set_initial_policy(c.policy);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("policy: ") + e.what());
  }
  const std::vector<std::string> names = critic_names(risk_names());
  if (c.critics.size() != names.size())
    throw std::invalid_argument("critics: " + std::to_string(c.critics.size()) + ", this run has " +
                                std::to_string(names.size()) + " (value and one risk critic per constraint)");
  for (std::size_t k = 0; k < names.size(); ++k) {
    agents::Critic& critic = k == 0 ? value_ : risk_critic(k - 1);
    const agents::NamedCritic& saved = c.critics[k];
    if (saved.name != names[k] || saved.critic.param_count() != critic.param_count() ||
        saved.critic.state_dim() != critic.state_dim() || saved.critic.config().hidden != critic.config().hidden)
      throw std::invalid_argument("critic " + std::to_string(k) + " ('" + saved.name + "'): this run's critic " +
                                  std::to_string(k) + " is '" + names[k] + "' with " +
                                  std::to_string(critic.param_count()) + " parameters");
    critic.params() = saved.critic.params();
  }
  if (c.normalizer.has_value() != normalizer_.has_value())
    throw std::invalid_argument(std::string("normalizer: the checkpoint has ") + (c.normalizer ? "one" : "none") +
                                ", this run " + (normalizer_ ? "one" : "none") + " (train.normalize_observations)");
  if (c.normalizer) {
    if (c.normalizer->dim() != normalizer_->dim())
      throw std::invalid_argument("normalizer: " + std::to_string(c.normalizer->dim()) + " entries, this run's " +
                                  std::to_string(normalizer_->dim()));
    normalizer_ = *c.normalizer;
  }
  try {
    algorithm_->restore(c.algorithm_state);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("the run's algorithm " + std::string(algorithm_->name()) + ": " + e.what());
  }

  // The training state.
  agents::StateReader r(c.training_state);
  const std::vector<std::int64_t> counters = r.integers("counters", 4);
  if (counters[0] < 0 || counters[0] > config_.epochs || counters[1] < 0 ||
      counters[1] >= config_.iterations_per_epoch || counters[2] < 0 || counters[3] < 0 ||
      counters[2] != counters[0] * config_.iterations_per_epoch + counters[1])
    throw std::invalid_argument("training state entry 'counters': epoch " + std::to_string(counters[0]) +
                                ", iteration " + std::to_string(counters[1]) + " of the next, " +
                                std::to_string(counters[2]) + " iterations in all do not fit " +
                                std::to_string(config_.epochs) + " epochs of " +
                                std::to_string(config_.iterations_per_epoch) + " iterations");
  const std::size_t m = 1 + extra_risks_.size();
  EpochSums sums_so_far;
  sums_so_far.iterations = static_cast<int>(counters[1]);
  const std::vector<std::int64_t> counts = r.integers("epoch_counts", 4);
  sums_so_far.samples = counts[0];
  sums_so_far.violations = counts[1];
  sums_so_far.episodes = static_cast<int>(counts[2]);
  sums_so_far.successes = static_cast<int>(counts[3]);
  sums_so_far.risk_samples = counts[0];
  if (config_.start_replay.fraction > 0.0) {
    sums_so_far.risk_samples = r.integers("epoch_risk_samples", 1)[0];
    if (sums_so_far.risk_samples < 0 || sums_so_far.risk_samples > counts[0])
      throw std::invalid_argument("training state entry 'epoch_risk_samples': " +
                                  std::to_string(sums_so_far.risk_samples) + " of " + std::to_string(counts[0]) +
                                  " samples");
  }
  const Eigen::VectorXd sums = r.reals("epoch_sums", sums_so_far.iterations > 0 ? static_cast<std::int64_t>(6 + m) : 0);
  if (sums_so_far.iterations > 0) {
    sums_so_far.kl = sums(0);
    sums_so_far.entropy = sums(1);
    sums_so_far.value_loss = sums(2);
    sums_so_far.risk_loss = sums(3);
    sums_so_far.return_sum = sums(4);
    sums_so_far.risk_sum = sums(5);
    sums_so_far.risk_targets.assign(sums.begin() + 6, sums.end());
  }
  const std::int64_t averaged_epochs = r.integers("averaged_epochs", 1)[0];
  if (averaged_epochs < 0 || averaged_epochs > std::min<std::int64_t>(counters[0], averaged_epochs_wanted()))
    throw std::invalid_argument("training state entry 'averaged_epochs': " + std::to_string(averaged_epochs) +
                                " epochs in the delivered policy's mean, this run averages at most " +
                                std::to_string(averaged_epochs_wanted()) + " (train.policy_average_fraction)");
  const Eigen::VectorXd averaged =
      r.reals("averaged_policy", averaged_epochs > 0 ? static_cast<std::int64_t>(policy_.param_count()) : 0);
  r.stream("critic_stream", critic_rng_);
  r.stream("algorithm_stream", algorithm_rng_);
  r.stream("eval_stream", eval_rng_);
  r.adam("adam." + names[0], value_adam_);
  for (std::size_t k = 0; k + 1 < names.size(); ++k)
    r.adam("adam." + names[k + 1], risk_adam(k));
  try {
    algorithm_->restore_resume_state(r.take_prefix("algorithm."));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("the run's algorithm " + std::string(algorithm_->name()) + ": " + e.what());
  }
  learners_.restore_state(r);
  r.expect_all_read();
  epoch_ = static_cast<int>(counters[0]);
  iterations_ = counters[2];
  env_steps_ = counters[3];
  epoch_sums_ = std::move(sums_so_far);
  averaged_epochs_ = static_cast<int>(averaged_epochs);
  if (averaged_epochs_ > 0) averaged_.params() = averaged;
  stopped_ = false;
}

}  // namespace kerb::algorithms
