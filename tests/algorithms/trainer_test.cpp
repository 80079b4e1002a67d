#include "kerb/algorithms/trainer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "kerb/algorithms/ppo.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace kerb::algorithms {
namespace {

struct TrainingSetup {
  sim::LaneKeepingSetup lane;
  TrainerConfig train;
  PpoConfig ppo;
};

// The shipped preset: the paper's settings.
TrainingSetup shipped() {
  sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
  TrainingSetup s{sim::load_lane_keeping(config), load_trainer_config(config), load_ppo_config(config)};
  return s;
}

std::unique_ptr<Trainer> make_trainer(const TrainingSetup& s, int threads) {
  auto make_env = [lane = s.lane](std::size_t i, std::size_t n) -> std::unique_ptr<sim::Env> {
    sim::LaneKeepingConfig c = lane.env;
    if (i < n) {
      c.start_stretch_count = static_cast<int>(n);
      c.start_stretch_index = static_cast<int>(i);
    }
    return std::make_unique<sim::LaneKeepingEnv>(lane.road, lane.vehicle, c);
  };
  const auto probe = make_env(0, 1);
  const agents::GaussianPolicy sizes(2, probe->spec().action_low, probe->spec().action_high, s.train.policy);
  return std::make_unique<Trainer>(s.train, make_env, std::make_unique<Ppo>(sizes.param_count(), s.ppo),
                                   threads);
}

TEST(Trainer, ResultsDoNotDependOnTheNumberOfThreads) {
  TrainingSetup s = shipped();
  s.train.iterations_per_epoch = 4;
  auto run = [&](int threads) {
    auto trainer = make_trainer(s, threads);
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
// controller (measured at this commit: PPO return -0.60, mean |d| 0.0100 m; baseline -1.60, 0.0152 m).
TEST(Trainer, PpoLearnsLaneKeepingAboutAsWellAsTheBaseline) {
  TrainingSetup s = shipped();
  s.train.epochs = 12;
  auto trainer = make_trainer(s, 2);
  trainer->run(nullptr);
  const agents::GaussianPolicy& policy = trainer->policy();
  agents::PolicyWorkspace ws;
  Eigen::MatrixXd state(2, 1);
  const auto ppo = sim::evaluate_lane_keeping(
      s.lane,
      [&](double d, double e) {
        state << d, e;
        return policy.mean_action(state, ws)(0, 0);
      },
      20, 7);
  const sim::LaneKeepingBaseline baseline;
  const auto reference = sim::evaluate_lane_keeping(
      s.lane, [&](double d, double e) { return baseline.steer_rad(d, e); }, 20, 7);
  EXPECT_EQ(ppo.departures, 0);
  EXPECT_LT(ppo.mean_abs_lateral_m, 1.5 * reference.mean_abs_lateral_m);
  EXPECT_GT(ppo.mean_return, reference.mean_return - 1.0);
}

}  // namespace
}  // namespace kerb::algorithms
