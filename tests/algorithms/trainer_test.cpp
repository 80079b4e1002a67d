#include "kerb/algorithms/trainer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/studies/lane_keeping_evaluation.hpp"
#include "training_setup.hpp"

namespace kerb::algorithms {
namespace {

using test_support::make_trainer;
using test_support::shipped;
using test_support::TrainingSetup;

// A seed fixes every number of a run, whatever the number of threads, for each algorithm.
TEST(Trainer, ResultsDoNotDependOnTheNumberOfThreads) {
  for (const std::string algo : {"ppo", "cpo", "pcpo"}) {
    SCOPED_TRACE(algo);
    TrainingSetup s = shipped();
    s.train.iterations_per_epoch = 4;
    auto run = [&](int threads) {
      auto trainer = make_trainer(s, threads, algo);
      std::vector<double> record;
      for (int e = 0; e < 2; ++e) {
        const EpochStats st = trainer->run_epoch();
        for (const double v :
             {double(st.env_steps), st.mean_return, st.risk_estimate, double(st.violations), st.eval_return,
              st.eval_risk_estimate, st.kl, st.entropy, st.value_loss, st.risk_loss}) {
          record.push_back(std::isnan(v) ? -1e300 : v);  // no episode finished yet: NaN, which != itself
        }
      }
      const Eigen::VectorXd& p = trainer->policy().params();
      record.insert(record.end(), p.data(), p.data() + p.size());
      return record;
    };
    const auto one = run(1);
    EXPECT_EQ(one, run(2));
    EXPECT_EQ(one, run(3));
  }
}

// A raised stop flag ends the run at the next iteration boundary, with the policy of that
// iteration: the same as a run that did only those iterations. The epoch in progress is left out.
TEST(Trainer, TheStopFlagEndsTheRunAtAnIterationBoundary) {
  for (const std::string algo : {"ppo", "pcpo"}) {
    SCOPED_TRACE(algo);
    TrainingSetup s = shipped();
    s.train.iterations_per_epoch = 4;
    s.train.epochs = 10;
    std::atomic<bool> stop{false};
    auto stopped = make_trainer(s, 1, algo);
    stopped->set_stop_flag(&stop);
    stopped->on_iteration([&](std::int64_t iteration, const UpdateDiagnostics&) { stop = iteration == 6; });
    int epochs_seen = 0;
    stopped->run([&](const EpochStats&, const Trainer&) { ++epochs_seen; });
    EXPECT_TRUE(stopped->stopped());
    EXPECT_EQ(stopped->iterations_done(), 6);
    EXPECT_EQ(stopped->epochs_done(), 1);  // epoch 2 was under way: no callback for it
    EXPECT_EQ(epochs_seen, 1);

    // The same 6 updates without a stop: 1 epoch of 4, then 2 of the next (the evaluation between
    // them draws from its own random stream).
    auto reference = make_trainer(s, 1, algo);
    std::atomic<bool> after_two{false};
    reference->set_stop_flag(&after_two);
    reference->run_epoch();
    reference->on_iteration([&](std::int64_t iteration, const UpdateDiagnostics&) { after_two = iteration == 6; });
    reference->run_epoch();
    EXPECT_EQ(reference->iterations_done(), 6);
    EXPECT_EQ(stopped->policy().params(), reference->policy().params());
    EXPECT_EQ(stopped->value_critic().params(), reference->value_critic().params());

  }
}

// A checkpoint holds everything the run depends on: a trainer resumed from one taken mid-epoch (after
// a stop) or at an epoch boundary ends as the run without a break, to the bit, whatever the threads.
TEST(Trainer, ResumedFromACheckpointItEndsAsTheRunWithoutABreak) {
  for (const std::string algo : {"ppo", "pid-lag", "pcpo"}) {
    SCOPED_TRACE(algo);
    TrainingSetup s = shipped();
    s.train.iterations_per_epoch = 3;
    s.train.epochs = 3;
    s.train.normalize_observations = algo == "ppo";
    s.train.policy_average_fraction = algo == "pcpo" ? 0.67 : 0.0;  // the last 2 epochs: resumed inside the mean
    s.train.start_replay.fraction = algo == "ppo" ? 0.0 : 0.5;  // the remembered risky starts resumed too
    s.train.start_replay.capacity = 4;
    if (algo == "pcpo") s.train.start_replay.source = agents::ReplaySource::kMeanAction;  // and the mean action's
    s.lane.env.max_episode_steps = 40;  // episodes that end and start again between checkpoints
    std::vector<EpochStats> reference_epochs;
    auto reference = make_trainer(s, 1, algo);
    reference->run([&](const EpochStats& st, const Trainer&) { reference_epochs.push_back(st); });
    const agents::Checkpoint want = reference->checkpoint();
    if (algo != "ppo") {  // the replay had risky starts to remember, and they are in the state
      std::size_t remembered = 0;
      for (const auto& [name, words] : want.training_state)
        if (name.ends_with(".risky_starts")) remembered += words.size();
      EXPECT_GT(remembered, 0u);
    }
    for (const std::int64_t stop_at : {4, 6}) {  // mid-epoch, at an epoch boundary
      SCOPED_TRACE(stop_at);
      std::atomic<bool> stop{false};
      auto first = make_trainer(s, 2, algo);
      first->set_stop_flag(&stop);
      first->on_iteration([&](std::int64_t iteration, const UpdateDiagnostics&) { stop = iteration == stop_at; });
      first->run(nullptr);
      ASSERT_TRUE(first->stopped());
      const agents::Checkpoint saved = first->checkpoint();
      auto resumed = make_trainer(s, 3, algo);
      resumed->resume(saved);
      EXPECT_EQ(resumed->iterations_done(), stop_at);
      std::vector<EpochStats> epochs;
      resumed->run([&](const EpochStats& st, const Trainer&) { epochs.push_back(st); });
      const agents::Checkpoint got = resumed->checkpoint();
      EXPECT_EQ(got.policy.params(), want.policy.params());
      ASSERT_EQ(got.critics.size(), want.critics.size());
      for (std::size_t k = 0; k < got.critics.size(); ++k)
        EXPECT_EQ(got.critics[k].critic.params(), want.critics[k].critic.params());
      EXPECT_EQ(got.algorithm_state, want.algorithm_state);
      EXPECT_EQ(got.training_state, want.training_state);
      EXPECT_EQ(got.normalizer.has_value(), want.normalizer.has_value());
      if (got.normalizer) {
        EXPECT_EQ(got.normalizer->m2(), want.normalizer->m2());
      }
      ASSERT_EQ(epochs.size(), static_cast<std::size_t>(3 - stop_at / 3));
      const EpochStats& a = epochs.back();
      const EpochStats& b = reference_epochs.back();
      EXPECT_EQ(a.epoch, b.epoch);
      EXPECT_EQ(a.episodes, b.episodes);
      EXPECT_EQ(a.violations, b.violations);
      EXPECT_EQ(a.kl, b.kl);
      EXPECT_EQ(a.value_loss, b.value_loss);
      EXPECT_EQ(a.risk_estimate, b.risk_estimate);
      EXPECT_EQ(a.eval_return, b.eval_return);
    }
  }
}

// With a replay of risky starts, the learners' statistics (and J_risk, the constraint's value) are of
// the episodes from the task's own starts: the replayed episodes are left out, and replays do happen.
TEST(Trainer, ReplayedEpisodesAreLeftOutOfTheLearnersStatistics) {
  for (const char* source : {"learners", "mean_action"}) {
  SCOPED_TRACE(source);
  TrainingSetup s = shipped();
  s.config.set_override("train.start_replay_fraction=0.5");
  s.config.set_override(std::string("train.start_replay_source=") + source);
  s.train = load_trainer_config(s.config);
  EXPECT_EQ(s.train.start_replay.source, std::string(source) == "learners" ? agents::ReplaySource::kLearners
                                                                         : agents::ReplaySource::kMeanAction);
  s.train.iterations_per_epoch = 1;  // one collect per epoch: the learners' last sets are the epoch's
  // Short episodes; long enough for the first policy's mean action to leave the lane from some starts.
  s.lane.env.max_episode_steps = std::string(source) == "learners" ? 8 : 40;
  auto trainer = make_trainer(s, 2, "cpo");
  int replayed_episodes = 0;
  for (int epoch = 0; epoch < (std::string(source) == "learners" ? 6 : 40); ++epoch) {
    const EpochStats st = trainer->run_epoch();
    int episodes = 0;
    std::int64_t violations = 0;
    for (const agents::SampleSet& set : trainer->learners().sets()) {
      for (const agents::EpisodeStats& e : set.finished) (e.replayed ? replayed_episodes : episodes) += 1;
      for (Eigen::Index t = 0; t < set.size(); ++t)
        violations += set.risks(0, t) > 0.0 && set.replayed[static_cast<std::size_t>(t)] == 0 ? 1 : 0;
    }
    EXPECT_EQ(st.episodes, episodes);
    EXPECT_EQ(st.violations, violations);
  }
  EXPECT_GT(replayed_episodes, 10);
  }
  sim::Config c = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  c.set_override("train.start_replay_source=evaluation");
  try {
    (void)load_trainer_config(c);
    ADD_FAILURE() << "an unknown replay source was accepted";
  } catch (const sim::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("train.start_replay_source"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("mean_action"), std::string::npos) << e.what();
  }
}

// What does not fit is refused, naming it: a policy without a training state, another algorithm.
TEST(Trainer, ResumeRefusesACheckpointOfAnotherRun) {
  TrainingSetup s = shipped();
  s.train.iterations_per_epoch = 2;
  auto ppo = make_trainer(s, 1, "ppo");
  ppo->run_epoch();
  agents::Checkpoint c = ppo->checkpoint();
  auto other = make_trainer(s, 1, "pid-lag");
  EXPECT_THROW(
      {
        try {
          other->resume(c);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("pid-lag"), std::string::npos) << e.what();
          throw;
        }
      },
      std::invalid_argument);
  c.training_state.clear();
  c.format_version = 2;
  auto fresh = make_trainer(s, 1, "ppo");
  try {
    fresh->resume(c);
    ADD_FAILURE() << "resumed without a training state";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("format version 2, which holds no training state"), std::string::npos)
        << e.what();
  }
}

// train.policy_average_fraction: the delivered policy is the mean of the policies at the ends of the
// last epochs (computed here as a plain sum), the learners' policy is untouched by it, and the
// evaluation measures the delivered one.
TEST(Trainer, PolicyAveragingDeliversTheMeanOfTheLastEpochsPolicies) {
  TrainingSetup s = shipped();
  s.train.iterations_per_epoch = 3;
  s.train.epochs = 5;
  auto plain = make_trainer(s, 1, "pcpo");
  s.train.policy_average_fraction = 0.5;  // ceil(2.5): the last 3 of 5 epochs
  auto averaging = make_trainer(s, 1, "pcpo");
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(plain->policy().params().size());
  for (int e = 1; e <= 5; ++e) {
    const EpochStats p = plain->run_epoch();
    const EpochStats a = averaging->run_epoch();
    EXPECT_EQ(plain->policy().params(), averaging->policy().params()) << e;  // learning is unchanged
    EXPECT_EQ(p.risk_estimate, a.risk_estimate) << e;
    if (e < 3) {  // before the window: the last policy, evaluated as without averaging
      EXPECT_EQ(&averaging->delivered_policy(), &averaging->policy());
      EXPECT_EQ(p.eval_return, a.eval_return) << e;
      continue;
    }
    sum += plain->policy().params();
    const Eigen::VectorXd mean = sum / static_cast<double>(e - 2);
    const Eigen::VectorXd& delivered = averaging->delivered_policy().params();
    EXPECT_LT((delivered - mean).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + mean.cwiseAbs().maxCoeff())) << e;
    if (e > 3) {
      EXPECT_GT((delivered - averaging->policy().params()).norm(), 0.0) << e;  // a mean, not the last
      EXPECT_NE(p.eval_return, a.eval_return) << e;  // the evaluation measures the mean
    }
  }
  EXPECT_EQ(averaging->averaged_epochs_wanted(), 3);
  s.train.policy_average_fraction = 1.5;
  EXPECT_THROW(make_trainer(s, 1), std::invalid_argument);
}

// The networks' shapes come from policy.hidden_layers/hidden_units, critic.hidden_layers/hidden_units
// and critic.risk_hidden_layers/risk_hidden_units (the risk critics default to the value critic's);
// the shipped presets keep the paper's 2 x 100.
TEST(Trainer, NetworkShapesComeFromTheConfig) {
  TrainingSetup s = shipped();
  EXPECT_EQ(s.train.policy.hidden, (std::vector<Eigen::Index>{100, 100}));
  EXPECT_EQ(s.train.critic.hidden, (std::vector<Eigen::Index>{100, 100}));
  EXPECT_EQ(s.train.risk_critic_hidden, (std::vector<Eigen::Index>{100, 100}));
  s.config.set_override("policy.hidden_units=7");
  s.config.set_override("policy.hidden_layers=3");
  s.config.set_override("critic.hidden_units=5");
  s.train = load_trainer_config(s.config);
  EXPECT_EQ(s.train.policy.hidden, (std::vector<Eigen::Index>{7, 7, 7}));
  EXPECT_EQ(s.train.critic.hidden, (std::vector<Eigen::Index>{5, 5}));
  EXPECT_EQ(s.train.risk_critic_hidden, (std::vector<Eigen::Index>{100, 100}));  // the preset's own keys
  sim::Config bare;  // without the risk critic's keys it follows the value critic
  bare.set_override("critic.hidden_units=5");
  EXPECT_EQ(load_trainer_config(bare).risk_critic_hidden, (std::vector<Eigen::Index>{5, 5}));
  s.config.set_override("critic.risk_hidden_layers=1");
  s.config.set_override("critic.risk_hidden_units=9");
  s.train = load_trainer_config(s.config);
  EXPECT_EQ(s.train.risk_critic_hidden, (std::vector<Eigen::Index>{9}));
  const auto trainer = make_trainer(s, 1);
  const Eigen::Index obs = trainer->policy().observation_dim();
  EXPECT_EQ(trainer->policy().config().hidden, (std::vector<Eigen::Index>{7, 7, 7}));
  EXPECT_EQ(trainer->value_critic().param_count(), (obs * 5 + 5) + (5 * 5 + 5) + (5 + 1));
  EXPECT_EQ(trainer->risk_critic().param_count(), (obs * 9 + 9) + (9 + 1));
  for (const std::string bad : {"policy.hidden_units=0", "critic.hidden_layers=9", "critic.risk_hidden_units=1.5"}) {
    sim::Config c = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
    c.set_override(bad);
    EXPECT_THROW(load_trainer_config(c), sim::ConfigError) << bad;
  }
}

// policy.mean_range_scale widens the range of the policy's tanh mean about the action range's centre
// (the environment still clips the actions): 1, the shipped presets', is the action range itself.
TEST(Trainer, MeanRangeScaleWidensThePolicysMeanRange) {
  TrainingSetup s = shipped();
  EXPECT_EQ(s.train.policy_mean_range_scale, 1.0);
  const auto plain = make_trainer(s, 1);
  s.config.set_override("policy.mean_range_scale=1.5");
  s.train = load_trainer_config(s.config);
  const auto wide = make_trainer(s, 1);
  const Eigen::VectorXd low = plain->policy().action_low(), high = plain->policy().action_high();
  EXPECT_LT(low(0), high(0));
  const Eigen::VectorXd centre = 0.5 * (low + high), half = 0.5 * (high - low);
  EXPECT_TRUE(wide->policy().action_low().isApprox(centre - 1.5 * half));
  EXPECT_TRUE(wide->policy().action_high().isApprox(centre + 1.5 * half));
  const sim::LaneKeepingEnv env(s.lane.road, s.lane.vehicle, s.lane.env);
  const agents::GaussianPolicy made = make_policy(env.spec(), s.train);
  EXPECT_TRUE(made.action_high().isApprox(wide->policy().action_high()));
  s.train.policy_mean_range_scale = 0.5;
  EXPECT_THROW(make_trainer(s, 1), std::invalid_argument);
  sim::Config c = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  c.set_override("policy.mean_range_scale=0.9");
  EXPECT_THROW(load_trainer_config(c), sim::ConfigError);
}

// policy.log_prob = "clipped" gives the policy the task's action bounds as its clip bounds (not the
// mean's widened range), so that the learners' log-probabilities are of the actions the environment
// applies: a sample beyond a bound then has the same log-probability however far beyond it lies.
TEST(Trainer, ClippedLogProbTakesTheTasksActionBounds) {
  TrainingSetup s = shipped();
  EXPECT_FALSE(s.train.policy_clipped_log_prob);
  EXPECT_TRUE(make_trainer(s, 1)->policy().config().clip_low.empty());
  s.config.set_override("policy.log_prob=clipped");
  s.config.set_override("policy.mean_range_scale=2");
  s.train = load_trainer_config(s.config);
  EXPECT_TRUE(s.train.policy_clipped_log_prob);
  const auto trainer = make_trainer(s, 1);
  const sim::LaneKeepingEnv env(s.lane.road, s.lane.vehicle, s.lane.env);
  const agents::GaussianPolicy& policy = trainer->policy();
  ASSERT_EQ(policy.config().clip_low.size(), env.spec().action_low.size());
  EXPECT_EQ(policy.config().clip_low, env.spec().action_low);
  EXPECT_EQ(policy.config().clip_high, env.spec().action_high);
  EXPECT_GT(policy.action_high()(0), env.spec().action_high[0]);  // the mean's range is wider
  const double high = env.spec().action_high[0];
  Eigen::MatrixXd state = Eigen::MatrixXd::Zero(env.spec().observation_dim(), 2);
  Eigen::MatrixXd actions(1, 2);
  actions << high + 0.01, high + 5.0;
  agents::PolicyWorkspace ws;
  const Eigen::VectorXd lp = policy.log_prob(state, actions, ws);
  EXPECT_EQ(lp(0), lp(1));
  EXPECT_LT(lp(0), 0.0);
  sim::Config c = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  c.set_override("policy.log_prob=censored");
  EXPECT_THROW(load_trainer_config(c), sim::ConfigError);
}

// progress.csv's one declaration: the fixed columns, then the task's metrics, then each further risk's
// pair, every name once, each column reading its own field of the epoch's statistics.
TEST(ProgressColumns, NameEveryFieldOnceInTheFilesOrder) {
  const auto columns = progress_columns({"collision", "success"}, {"collision", "lateral_acceleration"});
  std::vector<std::string> names;
  for (const auto& c : columns) names.push_back(c.name);
  ASSERT_EQ(names.size(), 19u + 2u + 2u);
  EXPECT_EQ(names.front(), "epoch");
  EXPECT_EQ(names[18], "steps_per_s");
  EXPECT_EQ((std::vector<std::string>(names.begin() + 19, names.end())),
            (std::vector<std::string>{"eval_collision", "eval_success", "risk_estimate_lateral_acceleration",
                                      "eval_risk_estimate_lateral_acceleration"}));
  std::vector<std::string> sorted = names;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end()) << "a column named twice";
  EpochStats s;
  s.epoch = 7;
  s.env_steps = 123456789012;
  s.mean_return = -4.5;
  s.eval_metrics = {0.25, 0.75};
  s.extra_risk_estimates = {1.5};
  s.extra_eval_risk_estimates = {2.5};
  s.steps_per_second = 99.0;
  auto value = [&](const std::string& name) {
    const auto it = std::find(names.begin(), names.end(), name);
    return columns[static_cast<std::size_t>(it - names.begin())].value(s);
  };
  EXPECT_EQ(value("epoch"), 7.0);
  EXPECT_EQ(value("env_steps"), 123456789012.0);
  EXPECT_EQ(value("mean_return"), -4.5);
  EXPECT_EQ(value("steps_per_s"), 99.0);
  EXPECT_EQ(value("eval_success"), 0.75);
  EXPECT_EQ(value("risk_estimate_lateral_acceleration"), 1.5);
  EXPECT_EQ(value("eval_risk_estimate_lateral_acceleration"), 2.5);
  EXPECT_TRUE(columns[0].integer);
  EXPECT_FALSE(columns[3].integer);
}

// iterations.csv's one declaration: the fixed columns, then the algorithm's extras by name; a later
// update that names other extras is an error, not a silently shifted row.
TEST(IterationColumns, FollowTheFirstUpdateAndRejectChangedExtras) {
  UpdateDiagnostics first;
  first.kl = 0.01;
  first.entropy = 1.5;
  first.surrogate_after = 0.25;
  first.policy_changed = false;
  first.extra = {{"c", -0.5}, {"case", 3.0}};
  const auto columns = iteration_columns(first);
  std::vector<std::string> names;
  for (const auto& c : columns) names.push_back(c.name);
  EXPECT_EQ(names, (std::vector<std::string>{"iteration", "kl", "entropy", "surrogate_after", "policy_changed",
                                             "c", "case"}));
  std::vector<double> row;
  for (const auto& c : columns) row.push_back(c.value(4, first));
  EXPECT_EQ(row, (std::vector<double>{4.0, 0.01, 1.5, 0.25, 0.0, -0.5, 3.0}));
  EXPECT_TRUE(columns[0].integer);
  EXPECT_TRUE(columns[4].integer);
  EXPECT_FALSE(columns[5].integer);
  UpdateDiagnostics renamed = first;
  renamed.extra[1].first = "lambda";
  EXPECT_EQ(columns[5].value(5, renamed), -0.5);
  EXPECT_THROW(columns[6].value(5, renamed), std::logic_error);
  UpdateDiagnostics shorter = first;
  shorter.extra.pop_back();
  EXPECT_THROW(columns[5].value(6, shorter), std::logic_error);
}

TEST(Trainer, RejectsSettingsOutOfRange) {
  TrainingSetup s = shipped();
  s.train.gamma = 1.5;
  EXPECT_THROW(make_trainer(s, 1), std::invalid_argument);
  s = shipped();
  s.train.learners = 0;
  EXPECT_THROW(make_trainer(s, 1), std::invalid_argument);
}

// PPO at the paper's settings learns lane keeping within 12 epochs (19 200 steps, seconds): its mean
// action, on 20 evaluation episodes, never leaves the lane and tracks about as well as the baseline
// controller (the figures of the run are in docs/training.md).
// The same with single-precision networks (policy.precision = critic.precision = "float").
TEST(Trainer, PpoLearnsLaneKeepingAboutAsWellAsTheBaseline) {
  for (const agents::Precision precision : {agents::Precision::kDouble, agents::Precision::kFloat}) {
    SCOPED_TRACE(agents::precision_name(precision));
    TrainingSetup s = shipped();
    s.train.epochs = 12;
    s.train.policy.precision = precision;
    s.train.critic.precision = precision;
    auto trainer = make_trainer(s, 2);
    trainer->run(nullptr);
    const agents::GaussianPolicy& policy = trainer->policy();
    agents::PolicyWorkspace ws;
    Eigen::MatrixXd state(2, 1);
    const auto ppo = studies::evaluate_lane_keeping(
        s.lane,
        [&](double d, double e) {
          state << d, e;
          return policy.mean_action(state, ws)(0, 0);
        },
        20, 7);
    const sim::LaneKeepingBaseline baseline;
    const auto reference = studies::evaluate_lane_keeping(
        s.lane, [&](double d, double e) { return baseline.steer_rad(d, e); }, 20, 7);
    EXPECT_EQ(ppo.departures, 0);
    EXPECT_LT(ppo.mean_abs_lateral_m, 1.5 * reference.mean_abs_lateral_m);
    EXPECT_GT(ppo.mean_return, reference.mean_return - 1.0);
  }
}

}  // namespace
}  // namespace kerb::algorithms
