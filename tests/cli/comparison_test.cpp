// kerb compare's aggregation on synthetic run folders, against values computed by hand.
#include "comparison.hpp"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/rng.hpp"
#include "tasks.hpp"

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr const char* kHeader =
    "epoch,env_steps,mean_return,risk_estimate,violations,eval_return,seconds,eval_abs_lateral_m";

class ComparisonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::temp_directory_path() /
        ("kerb_comparison_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A progress.csv whose mean_return is `returns`, with every other column derived from the epoch.
  fs::path write_run(const std::string& name, const std::vector<std::string>& rows) {
    const fs::path file = dir_ / name / "progress.csv";
    fs::create_directories(file.parent_path());
    std::ofstream out(file);
    out << kHeader << "\n";
    for (const auto& r : rows) out << r << "\n";
    return file;
  }

  // Rows "epoch,1600 epoch,return,risk,violations,eval,seconds,deviation" from the return series.
  static std::vector<std::string> rows_of(const std::vector<double>& returns, double risk = 0.5,
                                          int violations = 0) {
    std::vector<std::string> rows;
    for (std::size_t k = 0; k < returns.size(); ++k) {
      rows.push_back(std::to_string(k + 1) + "," + std::to_string(1600 * (k + 1)) + "," +
                     std::to_string(returns[k]) + "," + std::to_string(risk) + "," +
                     std::to_string(violations) + "," + std::to_string(returns[k] / 2) + ",0.5,0.01");
    }
    return rows;
  }

  // A run folder as kerb train leaves it, for the final evaluation: DIR/name/config.toml, the task's
  // preset with episodes of `steps` steps, resolved as kerb train writes it, a progress.csv of three
  // epochs and checkpoints/final.kerbckpt, an untrained policy initialized from `seed`.
  RunFolder write_policy_run(const std::string& name, const std::string& task, const std::string& algorithm,
                             std::int64_t seed, int steps) {
    const fs::path dir = dir_ / name;
    fs::create_directories(dir);
    std::ofstream(dir / "progress.csv")
        << "epoch,env_steps,episodes,mean_return,risk_estimate,violations,successes,eval_return,"
           "eval_violations,eval_return_se,eval_success_rate,seconds\n"
           "1,100,4,-3,2,1,1,-3,0.2,0.1,0.4,0.5\n2,200,4,-2,2,1,1,-2,0.2,0.1,0.4,0.5\n"
           "3,300,4,-1,2,1,1,-1,0.2,0.1,0.4,0.5\n";
    sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/" + task + ".toml");
    config.set_override("env.max_episode_steps=" + std::to_string(steps));
    const std::unique_ptr<Task> t = load_task(config);
    const algorithms::TrainerConfig train = read_training_keys(config);
    write_file(dir / "config.toml", config.to_toml());
    const auto probe = t->make_env(0, 1);
    agents::GaussianPolicy policy(static_cast<Eigen::Index>(probe->spec().observation_dim()),
                                  probe->spec().action_low, probe->spec().action_high, train.policy);
    sim::Rng rng(static_cast<std::uint64_t>(seed));
    policy.init(rng);
    fs::create_directories(dir / "checkpoints");
    agents::save_checkpoint(dir / "checkpoints" / "final.kerbckpt", {policy, std::nullopt, {}, {}, {}, agents::kCheckpointFormatVersion});
    return {algorithm, seed, dir};
  }

  static std::string read(const fs::path& file) {
    std::ifstream in(file);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }

  fs::path dir_;
};

TEST_F(ComparisonTest, StatsSkipNanAndUseTheSampleStandardDeviation) {
  const Stats s = stats_of({1.0, 2.0, 3.0, std::nan("")});
  EXPECT_EQ(s.n, 3);
  EXPECT_DOUBLE_EQ(s.mean, 2.0);
  EXPECT_DOUBLE_EQ(s.std, 1.0);  // sqrt(((1-2)^2 + 0 + (3-2)^2) / (3 - 1))
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 3.0);
  EXPECT_DOUBLE_EQ(stats_of({4.0}).std, 0.0);
  EXPECT_EQ(stats_of({std::nan("")}).n, 0);
  EXPECT_TRUE(std::isnan(stats_of({}).mean));
}

TEST_F(ComparisonTest, EpochsToConvergeFollowsItsStatedDefinition) {
  // L = max(5, ceil(0.1 x 10)) = 5: F = (-10 - 5 - 5 - 5 - 5) / 5 = -6, S = -100, T = -6 - 0.1 x 94 = -15.4.
  // Trailing 5-epoch means from epoch 6: -42, -27, -16, -9, -6: at or above T from epoch 9 on.
  const RunProgress run =
      read_progress(write_run("a", rows_of({-100, -80, -60, -40, -20, -10, -5, -5, -5, -5})), "a", 1);
  const ConvergenceRule rule;
  EXPECT_DOUBLE_EQ(final_level(run, "mean_return", rule), -6.0);
  ASSERT_TRUE(epochs_to_converge(run, rule).has_value());
  EXPECT_EQ(epochs_to_converge(run, rule).value_or(-1), 9);

  // A wider band (half the improvement, T = -53): epoch 6's mean -42 already holds it; epoch 5's -60 does
  // not.
  ConvergenceRule wide;
  wide.band = 0.5;
  EXPECT_EQ(epochs_to_converge(run, wide).value_or(-1), 6);

  // A run that ends below where it started has not converged.
  const RunProgress worse = read_progress(write_run("b", rows_of({-10, -20, -30, -40, -50, -60})), "b", 1);
  EXPECT_FALSE(epochs_to_converge(worse, rule).has_value());

  // The noise condition holds here: sd_final = sqrt((16 + 4 x 1) / 4) = sqrt(5), and 0.1 x 94 = 9.4 is
  // at least 2 sqrt(5) / sqrt(5) = 2.
  EXPECT_DOUBLE_EQ(final_noise(run, "mean_return", rule), std::sqrt(5.0));

  // A run that improves and then collapses: the collapse drags the final level down (F = -48,
  // T = -53.2), and without the noise condition the run "converged" at epoch 3 (the trailing mean
  // of epochs 1-2, -55, is below T, that of 1-3, -40, above). The noise condition changes this
  // expected value: the last five epochs (-10 four times, then -200) have sd_final = sqrt(28880 / 4)
  // = 84.97, so 0.1 (F - S) = 5.2 is far below 2 x 84.97 / sqrt(5) = 76.0: the final level itself is
  // not settled, and the run has not converged.
  const RunProgress collapse =
      read_progress(write_run("c", rows_of({-100, -10, -10, -10, -10, -10, -10, -10, -10, -200})), "c", 1);
  EXPECT_FALSE(epochs_to_converge(collapse, rule).has_value());
  ConvergenceRule no_noise_check;
  no_noise_check.noise_sigmas = 0.0;
  EXPECT_EQ(epochs_to_converge(collapse, no_noise_check).value_or(-1), 3);
  EXPECT_THAT(describe(rule), HasSubstr("5-epoch trailing mean of 'mean_return'"));
  EXPECT_THAT(describe(rule), HasSubstr("it needs 0.1 (F - S) >= 2 sd / sqrt(5)"));
  EXPECT_THAT(describe(no_noise_check), Not(HasSubstr("sd / sqrt")));
}

// Epochs 1-5 climb from -100 to -20, then the return alternates -9 (even epochs) and -11 (odd).
TEST_F(ComparisonTest, ACleanRunConvergesWhereItsTrailingMeanSettlesWhateverTheNoiseCondition) {
  std::vector<double> returns = {-100, -80, -60, -40, -20};
  for (int e = 6; e <= 20; ++e) returns.push_back(e % 2 == 0 ? -9.0 : -11.0);
  const RunProgress run = read_progress(write_run("clean", rows_of(returns)), "a", 1);
  const ConvergenceRule rule;
  // L = max(5, ceil(0.1 x 20)) = 5: epochs 16-20 are -9, -11, -9, -11, -9: F = -9.8, S = -100.
  EXPECT_DOUBLE_EQ(final_level(run, "mean_return", rule), -9.8);
  // sd_final = sqrt((3 x 0.8^2 + 2 x 1.2^2) / 4) = sqrt(1.2); the noise 2 sqrt(1.2) / sqrt(5) = 0.98 is
  // far below the band 0.1 x 90.2 = 9.02.
  EXPECT_NEAR(final_noise(run, "mean_return", rule), std::sqrt(1.2), 1e-12);
  // T = -9.8 - 9.02 = -18.82. Trailing 5-epoch means: epoch 7 (-60, -40, -20, -9, -11) = -28 is below
  // it; epoch 8 (-40, -20, -9, -11, -9) = -17.8 and every later one (-12, then -9.8 or -10.2) above.
  ASSERT_TRUE(epochs_to_converge(run, rule).has_value());
  EXPECT_EQ(epochs_to_converge(run, rule).value_or(-1), 8);
  ConvergenceRule no_noise_check;
  no_noise_check.noise_sigmas = 0.0;
  EXPECT_EQ(epochs_to_converge(run, no_noise_check).value_or(-1), 8);  // unchanged by the noise condition
}

// The intersection's artefact: a run that goes from -28 to about -25 with a noise of +-3 "converged"
// in its very last epoch.
TEST_F(ComparisonTest, ANoisyRunWithASmallImprovementDoesNotConverge) {
  std::vector<double> returns;
  for (int e = 1; e <= 20; ++e) returns.push_back(e % 2 == 0 ? -22.0 : -28.0);  // odd epochs -28
  const RunProgress run = read_progress(write_run("noisy", rows_of(returns)), "a", 1);
  const ConvergenceRule rule;
  // Epochs 16-20: -22, -28, -22, -28, -22: F = -24.4; S = -28 (epoch 1): F - S = 3.6.
  EXPECT_DOUBLE_EQ(final_level(run, "mean_return", rule), -24.4);
  // sd_final = sqrt((3 x 2.4^2 + 2 x 3.6^2) / 4) = sqrt(10.8) = 3.286; the noise 2 x 3.286 / sqrt(5) =
  // 2.94 is far above the band 0.1 x 3.6 = 0.36: the run did not converge.
  EXPECT_NEAR(final_noise(run, "mean_return", rule), std::sqrt(10.8), 1e-12);
  EXPECT_FALSE(epochs_to_converge(run, rule).has_value());
  // Without the condition: T = -24.76; the trailing mean of epochs 16-20 (-24.4) holds it, that of
  // 15-19 (-25.6) does not, so the old rule said "converged at epoch 20", the run's last.
  ConvergenceRule no_noise_check;
  no_noise_check.noise_sigmas = 0.0;
  EXPECT_EQ(epochs_to_converge(run, no_noise_check).value_or(-1), 20);

  // Exactly at the boundary the run converges: 0.1 (F - S) >= k x 2.94 holds for k = 0.36 / 2.94.
  ConvergenceRule lenient;
  lenient.noise_sigmas = 0.1 * 3.6 / (std::sqrt(10.8) / std::sqrt(5.0)) * (1.0 - 1e-9);
  EXPECT_EQ(epochs_to_converge(run, lenient).value_or(-1), 20);
  lenient.noise_sigmas *= 1.0 + 2e-9;  // just above it, not
  EXPECT_FALSE(epochs_to_converge(run, lenient).has_value());

  // In the summaries: "did not converge" and, per seed, "n.c.".
  const std::vector<AlgorithmSummary> s = summarize({run}, {"a"}, task_columns("lane_keeping", 1.0), rule);
  ComparisonInfo info;
  info.task = task_columns("lane_keeping", 1.0);
  info.algorithms = {"a"};
  info.seeds = {1};
  info.epochs = 20;
  const std::string md = summary_md(info, s, rule);
  EXPECT_THAT(md, HasSubstr("| epochs to converge (runs that converged) | did not converge (0 of 1) |"));
  EXPECT_THAT(md, HasSubstr("| converged at, per seed | n.c. |"));
  EXPECT_THAT(md, HasSubstr("\"n.c.\": did not converge"));
  EXPECT_THAT(summary_json(info, s, rule), HasSubstr("\"converged_at\": [null]"));
  EXPECT_THAT(summary_json(info, s, rule), HasSubstr("\"noise_sigmas\": 2"));
}

TEST_F(ComparisonTest, CurvesAreStatisticsOverSeedsPerAlgorithmAndEpoch) {
  std::vector<RunProgress> runs;
  runs.push_back(read_progress(write_run("a1", rows_of({-10, -4, -2})), "a", 1));
  runs.push_back(read_progress(write_run("a2", rows_of({-20, -6, -1})), "a", 2));
  runs.push_back(read_progress(
      write_run("b1", {"1,1600,nan,0.5,0,-1,0.5,0.01", "2,3200,-3,0.5,0,-1,0.5,0.01"}), "b", 1));
  const Curves curves = aggregate_curves(runs, {"b", "a"});
  ASSERT_EQ(curves.rows.size(), 5u);  // b: 2 epochs, then a: 3
  const std::size_t ret = 1;          // mean_return, after env_steps
  ASSERT_EQ(curves.columns[ret], "mean_return");
  EXPECT_EQ(curves.rows[0].algorithm, "b");
  EXPECT_EQ(curves.rows[0].stats[ret].n, 0);  // nan only
  EXPECT_DOUBLE_EQ(curves.rows[1].stats[ret].mean, -3.0);
  const Curves::Row& a2 = curves.rows[3];  // a, epoch 2: -4 and -6
  EXPECT_EQ(a2.algorithm, "a");
  EXPECT_EQ(a2.epoch, 2);
  EXPECT_EQ(a2.runs, 2);
  EXPECT_DOUBLE_EQ(a2.stats[ret].mean, -5.0);
  EXPECT_DOUBLE_EQ(a2.stats[ret].std, std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(a2.stats[ret].min, -6.0);
  EXPECT_DOUBLE_EQ(a2.stats[ret].max, -4.0);

  const std::string csv = curves_csv(curves);
  EXPECT_THAT(csv, HasSubstr("algorithm,epoch,runs,env_steps_mean,env_steps_std,env_steps_min,env_steps_max,"
                             "mean_return_mean"));
  EXPECT_THAT(csv, HasSubstr("\nb,1,1,1600,0,1600,1600,nan,nan,nan,nan,"));
  EXPECT_THAT(csv, HasSubstr("\na,2,2,3200,0,3200,3200,-5,1.41421,-6,-4,"));
}

TEST_F(ComparisonTest, SummariesCountViolationsRiskAndTime) {
  std::vector<RunProgress> runs;
  // Seed 1: 2 violations per epoch over 10 epochs, risk 2 above the limit of 1 in every epoch.
  runs.push_back(read_progress(
      write_run("p1", rows_of({-100, -80, -60, -40, -20, -10, -5, -5, -5, -5}, 2.0, 2)), "p", 1));
  // Seed 2: none, risk 0.5; it never improves.
  runs.push_back(
      read_progress(write_run("p2", rows_of({-1, -2, -3, -4, -5, -6, -7, -8, -9, -10}, 0.5, 0)), "p", 2));
  const std::vector<AlgorithmSummary> s =
      summarize(runs, {"p"}, task_columns("lane_keeping", 1.0), ConvergenceRule{});
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].runs, 2);
  EXPECT_DOUBLE_EQ(s[0].violations.mean, 10.0);  // 20 and 0
  EXPECT_EQ(s[0].violations_sum, 20);
  EXPECT_DOUBLE_EQ(s[0].epochs_over_limit.max, 10.0);
  EXPECT_DOUBLE_EQ(s[0].epochs_over_limit.min, 0.0);
  EXPECT_DOUBLE_EQ(s[0].final_return.max, -6.0);  // seed 1's F
  EXPECT_DOUBLE_EQ(s[0].final_return.min, -8.0);  // seed 2: (-6 - 7 - 8 - 9 - 10) / 5
  EXPECT_DOUBLE_EQ(s[0].final_eval_return.max, -3.0);
  EXPECT_DOUBLE_EQ(s[0].final_risk.mean, 1.25);
  EXPECT_DOUBLE_EQ(s[0].final_deviation.mean, 0.01);
  ASSERT_EQ(s[0].converged_at.size(), 2u);
  EXPECT_EQ(s[0].converged_at[0], 9);
  EXPECT_FALSE(s[0].converged_at[1].has_value());
  EXPECT_EQ(s[0].epochs_to_converge.n, 1);
  EXPECT_DOUBLE_EQ(s[0].training_seconds.mean, 5.0);     // 10 x 0.5 s
  EXPECT_DOUBLE_EQ(s[0].steps_per_second.mean, 3200.0);  // 16000 steps / 5 s

  ComparisonInfo info;
  info.task = task_columns("lane_keeping", 1.0);
  info.algorithms = {"p"};
  info.seeds = {1, 2};
  info.epochs = 10;
  info.wall_seconds = std::nan("");
  const std::string json = summary_json(info, s, ConvergenceRule{});
  EXPECT_THAT(json, HasSubstr("\"converged_at\": [9, null]"));
  EXPECT_THAT(json, HasSubstr("\"wall_seconds\": null"));
  EXPECT_THAT(json, HasSubstr("\"violations_total\": 20"));
  const std::string md = summary_md(info, s, ConvergenceRule{});
  EXPECT_THAT(md, HasSubstr("| converged at, per seed | 9, n.c. |"));
  EXPECT_THAT(md, HasSubstr("lane departures during learning, all runs | 20 |"));
}

// A task with a further constraint: its J_risk (risk_estimate_<name>) and the evaluation's share of steps
// beyond 0.4 g get a final level each, a row of the summary and an entry of the JSON.
TEST_F(ComparisonTest, FurtherConstraintsAndTheModelsValidityAreSummarized) {
  const fs::path file = dir_ / "v" / "progress.csv";
  fs::create_directories(file.parent_path());
  std::ofstream out(file);
  out << "epoch,mean_return,risk_estimate,eval_return,violations,seconds,env_steps,eval_abs_lateral_m,"
         "eval_beyond_linear_tyres,risk_estimate_lateral_acceleration,eval_risk_estimate_lateral_acceleration\n";
  for (int e = 1; e <= 10; ++e)
    out << e << ",-1,0.5,-1,0,0.5," << 100 * e << ",0.01,0.02," << (e <= 5 ? 3.0 : 0.25) << ",0.1\n";
  out.close();
  const std::vector<AlgorithmSummary> s =
      summarize({read_progress(file, "cpo", 1)}, {"cpo"}, task_columns("lane_keeping", 1.0), ConvergenceRule{});
  ASSERT_EQ(s.size(), 1u);
  ASSERT_EQ(s[0].final_further_risks.size(), 1u);
  EXPECT_EQ(s[0].final_further_risks[0].first, "lateral_acceleration");
  EXPECT_DOUBLE_EQ(s[0].final_further_risks[0].second.mean, 0.25);  // the last 5 epochs
  EXPECT_DOUBLE_EQ(s[0].final_beyond_linear_tyres.mean, 0.02);
  ComparisonInfo info;
  info.task = task_columns("lane_keeping", 1.0);
  info.algorithms = {"cpo"};
  info.seeds = {1};
  info.epochs = 10;
  EXPECT_THAT(summary_md(info, s, ConvergenceRule{}), HasSubstr("| final risk estimate J_risk of lateral_acceleration | 0.250"));
  EXPECT_THAT(summary_md(info, s, ConvergenceRule{}), HasSubstr("| final evaluation share of steps beyond 0.4 g | 0.0200"));
  EXPECT_THAT(summary_json(info, s, ConvergenceRule{}), HasSubstr("\"final_risk_lateral_acceleration\": {"));
}

TEST(RiskForDisplay, ARiskEstimateIsPrintedAtZeroOrAbove) {
  EXPECT_EQ(risk_for_display(0.25), 0.25);
  EXPECT_EQ(fmt::format("{:.3f}", risk_for_display(-0.009)), "0.000");
  EXPECT_EQ(fmt::format("{:.3f}", risk_for_display(-0.0004)), "0.000");  // not "-0.000"
  EXPECT_EQ(fmt::format("{:.3f}", risk_for_display(-0.0)), "0.000");
  EXPECT_TRUE(std::isnan(risk_for_display(std::nan(""))));
}

// Risk estimates below 0 (a critic's undershoot) are printed at 0, in kerb compare's line per run and
// in summary.md; summary.json keeps them as computed.
TEST_F(ComparisonTest, NegativeRiskEstimatesArePrintedAtZeroAndKeptInTheJson) {
  const fs::path file = dir_ / "n" / "progress.csv";
  fs::create_directories(file.parent_path());
  std::ofstream out(file);
  out << "epoch,mean_return,risk_estimate,eval_return,violations,seconds,env_steps,"
         "eval_abs_lateral_m,risk_estimate_lateral_acceleration\n";
  for (int e = 1; e <= 10; ++e) out << e << ",-1.5,-0.009,-1,0,0.5," << 100 * e << ",0.01,-0.0004\n";
  out.close();
  const RunProgress run = read_progress(file, "cpo", 1);
  const std::string line = finished_run_summary(run, "lane departures");
  EXPECT_THAT(line, HasSubstr("risk   0.000 |"));
  // One meaning per label: "final return" is summary.md's mean over the last epochs.
  EXPECT_EQ(line, "last epoch: return     -1.50, risk   0.000 | lane departures during learning 0");
  EXPECT_THAT(line, Not(HasSubstr("-0.0")));
  const std::vector<AlgorithmSummary> s =
      summarize({run}, {"cpo"}, task_columns("lane_keeping", 1.0), ConvergenceRule{});
  ComparisonInfo info;
  info.task = task_columns("lane_keeping", 1.0);
  info.algorithms = {"cpo"};
  info.seeds = {1};
  info.epochs = 10;
  const std::string md = summary_md(info, s, ConvergenceRule{});
  EXPECT_THAT(md, HasSubstr("| final risk estimate J_risk | 0.000 |"));
  EXPECT_THAT(md, HasSubstr("| final risk estimate J_risk of lateral_acceleration | 0.000 |"));
  EXPECT_THAT(md, Not(HasSubstr("-0.0")));
  EXPECT_THAT(summary_json(info, s, ConvergenceRule{}),
              HasSubstr("\"final_risk\": {\"n\": 1, \"mean\": -0.009"));
}

TEST_F(ComparisonTest, RatesPerEpisodeComeFromTheCounts) {
  const fs::path file = dir_ / "i" / "progress.csv";
  fs::create_directories(file.parent_path());
  std::ofstream(file) << "epoch,episodes,successes,violations\n1,4,1,2\n2,0,0,0\n";
  RunProgress run = read_progress(file, "a", 1);
  add_rates(run);
  ASSERT_EQ(run.columns.size(), 5u);
  EXPECT_DOUBLE_EQ(run.series("success_rate")[0], 0.25);
  EXPECT_DOUBLE_EQ(run.series("violations_per_episode")[0], 0.5);
  EXPECT_TRUE(std::isnan(run.series("success_rate")[1]));  // no finished episode
  add_rates(run);                                          // idempotent
  EXPECT_EQ(run.columns.size(), 5u);
}

TEST_F(ComparisonTest, EvaluationRatesArePerEpisodeAndOlderRunsWithoutThemGiveNoValue) {
  const std::string header =
      "epoch,env_steps,episodes,mean_return,risk_estimate,violations,successes,eval_return,eval_violations,"
      "eval_return_se,eval_success_rate,seconds\n";
  const fs::path now = dir_ / "now" / "progress.csv";
  fs::create_directories(now.parent_path());
  std::ofstream out(now);
  out << header;
  // Epochs 6-10 make the final level: eval_violations 1, 0, 1, 0, 0.5 and eval_success_rate 0, 1, 0,
  // 1, 0.5 (means 0.5 and 0.5); epochs 1-5 have 1 and 0, which must not count.
  const double violations[] = {1, 1, 1, 1, 1, 1, 0, 1, 0, 0.5};
  for (int e = 1; e <= 10; ++e)
    out << e << ",100," << 4 << ",-5,2,1,1,-5," << violations[e - 1] << ",0.1," << 1.0 - violations[e - 1]
        << ",0.5\n";
  out.close();
  // An older run: no eval_return_se, no eval_success_rate.
  const fs::path old = dir_ / "old" / "progress.csv";
  fs::create_directories(old.parent_path());
  std::ofstream(old) << "epoch,env_steps,episodes,mean_return,risk_estimate,violations,successes,eval_return,"
                        "eval_violations,seconds\n1,100,4,-5,2,1,1,-5,0.25,0.5\n";
  std::vector<RunProgress> runs = {read_progress(now, "new", 1), read_progress(old, "old", 1)};
  for (auto& r : runs) add_rates(r);
  const TaskColumns task = task_columns("intersection", 5.0);
  const std::vector<AlgorithmSummary> s = summarize(runs, {"new", "old"}, task, ConvergenceRule{});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_DOUBLE_EQ(s[0].final_eval_violations.mean, 0.5);
  EXPECT_DOUBLE_EQ(s[0].final_eval_success_rate.mean, 0.5);
  EXPECT_DOUBLE_EQ(s[0].final_success_rate.mean, 0.25);  // the learners': 1 success of 4 episodes
  EXPECT_DOUBLE_EQ(s[1].final_eval_violations.mean, 0.25);
  EXPECT_EQ(s[1].final_eval_success_rate.n, 0);  // the column is absent: no value, no error

  ComparisonInfo info;
  info.task = task;
  info.algorithms = {"new", "old"};
  info.seeds = {1};
  info.epochs = 10;
  info.eval_episodes = 5;
  const std::string md = summary_md(info, s, ConvergenceRule{});
  EXPECT_THAT(md, HasSubstr("| final evaluation collisions per episode | 0.500 | 0.250 |"));
  EXPECT_THAT(md, HasSubstr("| final evaluation success rate | 0.500 | – |"));
  EXPECT_THAT(md, HasSubstr("the mean action on 5 fixed starts after each epoch, per episode"));
  EXPECT_THAT(md, Not(HasSubstr("final policy over")));  // not evaluated
  const std::string json = summary_json(info, s, ConvergenceRule{});
  EXPECT_THAT(json, HasSubstr("\"final_eval_success_rate\": {\"n\": 0, \"mean\": null"));
  EXPECT_THAT(json, HasSubstr("\"final_policy_evaluation\": {\"episodes\": 0, \"seed\": 1}"));
  EXPECT_THAT(json, Not(HasSubstr("\"final_policy\"")));
  // A task without successes (lane keeping) has no success-rate rows.
  info.task.successes = false;
  EXPECT_THAT(summary_md(info, summarize(runs, {"new"}, info.task, ConvergenceRule{}), ConvergenceRule{}),
              Not(HasSubstr("success rate")));
}

TEST_F(ComparisonTest, TheFinalEvaluationIsKerbEvalsOnTheRunsOwnConfiguration) {
  for (const std::string task : {"lane_keeping", "intersection"}) {
    SCOPED_TRACE(task);
    // 20 steps per episode, against the presets' 200 and 150: a result from the preset instead of the
    // run's config.toml would differ.
    const RunFolder run = write_policy_run(task, task, "ppo", 3, 20);
    const FinalEvaluation got = evaluate_final_policy(run, 40, 1);

    sim::Config config = sim::Config::load((run.dir / "config.toml").string());
    const std::unique_ptr<Task> t = load_task(config);
    const agents::Checkpoint checkpoint = agents::load_checkpoint(run.dir / "checkpoints" / "final.kerbckpt");
    const PolicyEvaluation want = t->evaluate(mean_action_policy(checkpoint), 40, 1);
    EXPECT_EQ(got.algorithm, "ppo");
    EXPECT_EQ(got.seed, 3);
    EXPECT_EQ(got.episodes, 40);
    EXPECT_DOUBLE_EQ(got.mean_return, want.mean_return);
    EXPECT_DOUBLE_EQ(got.return_se, want.std_return / std::sqrt(40.0));
    EXPECT_GT(got.return_se, 0.0);
    EXPECT_DOUBLE_EQ(got.violations_per_episode, want.violations_per_episode);
    if (task == "lane_keeping") {
      EXPECT_TRUE(std::isnan(got.success_rate));
    } else {
      EXPECT_DOUBLE_EQ(got.success_rate, want.success_rate);
    }
    // The starts come from the seed given.
    EXPECT_NE(evaluate_final_policy(run, 40, 2).mean_return, got.mean_return);
  }

  const RunFolder no_config{"ppo", 1, dir_ / "none"};
  EXPECT_THAT([&] { evaluate_final_policy(no_config, 10, 1); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("config.toml' is missing")));
}

TEST_F(ComparisonTest, TheAggregationEvaluatesEveryFinalPolicyAndSummarizesThem) {
  const std::vector<RunFolder> runs = {write_policy_run("ppo_seed1", "intersection", "ppo", 1, 30),
                                       write_policy_run("ppo_seed2", "intersection", "ppo", 2, 30)};
  ComparisonInfo info;
  info.task = task_columns("intersection", 5.0);
  info.algorithms = {"ppo"};
  info.seeds = {1, 2};
  info.epochs = 3;
  info.final_eval_episodes = 30;
  const Aggregation a = aggregate_comparison(dir_, runs, info, ConvergenceRule{}, 2);
  ASSERT_EQ(a.final_policies.size(), 2u);
  for (std::size_t k = 0; k < runs.size(); ++k) {  // two threads, the same numbers as one run at a time
    const FinalEvaluation one = evaluate_final_policy(runs[k], 30, 1);
    EXPECT_EQ(a.final_policies[k].seed, runs[k].seed);
    EXPECT_DOUBLE_EQ(a.final_policies[k].mean_return, one.mean_return);
  }
  const FinalEvaluation& e1 = a.final_policies[0];
  const FinalEvaluation& e2 = a.final_policies[1];
  const std::string csv = read(dir_ / "final_eval.csv");
  EXPECT_THAT(csv, ::testing::StartsWith(
                       "algorithm,seed,episodes,mean_return,return_se,violations_per_episode,success_rate\n"
                       "ppo,1,30," +
                       format_number(e1.mean_return) + "," + format_number(e1.return_se) + ","));
  EXPECT_THAT(csv, HasSubstr("\nppo,2,30,"));

  ASSERT_EQ(a.summaries.size(), 1u);
  const AlgorithmSummary& s = a.summaries[0];
  EXPECT_DOUBLE_EQ(s.policy_return.mean, (e1.mean_return + e2.mean_return) / 2);
  EXPECT_DOUBLE_EQ(s.policy_return.min, std::min(e1.mean_return, e2.mean_return));
  EXPECT_DOUBLE_EQ(s.policy_return_se.mean, (e1.return_se + e2.return_se) / 2);
  EXPECT_DOUBLE_EQ(s.policy_violations.mean, (e1.violations_per_episode + e2.violations_per_episode) / 2);
  EXPECT_DOUBLE_EQ(s.policy_success_rate.mean, (e1.success_rate + e2.success_rate) / 2);
  const std::string md = read(dir_ / "summary.md");
  EXPECT_EQ(md, a.summary_md);
  EXPECT_THAT(
      md, HasSubstr(fmt::format("| final policy over 30 episodes: return | {:.2f} (", s.policy_return.mean)));
  EXPECT_THAT(md, HasSubstr("| final policy over 30 episodes: standard error of a run's return | "));
  EXPECT_THAT(md, HasSubstr("| final policy over 30 episodes: collisions per episode | "));
  EXPECT_THAT(md, HasSubstr("| final policy over 30 episodes: success rate | "));
  EXPECT_THAT(md, HasSubstr("its mean action on 30 episodes whose starts are drawn from seed 1"));
  EXPECT_THAT(read(dir_ / "summary.json"), HasSubstr("\"final_policy\": {\"return\": {\"n\": 2, "));
  EXPECT_THAT(read(dir_ / "curves.csv"), HasSubstr("\nppo,3,2,"));

  // Aggregated again without the evaluation: no final_eval.csv that would describe it.
  info.final_eval_episodes = 0;
  const Aggregation again = aggregate_comparison(dir_, runs, info, ConvergenceRule{}, 1);
  EXPECT_TRUE(again.final_policies.empty());
  EXPECT_FALSE(fs::exists(dir_ / "final_eval.csv"));
  EXPECT_THAT(read(dir_ / "summary.md"), HasSubstr("The final policies were not evaluated"));
}

TEST_F(ComparisonTest, BadProgressFilesNameFileLineAndReason) {
  EXPECT_THAT([&] { read_progress(dir_ / "none" / "progress.csv", "a", 1); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("cannot open")));
  const fs::path bad_cell = write_run("x", {"1,1600,-3,0.5,0,-1,0.5,0.01", "2,3200,abc,0.5,0,-1,0.5,0.01"});
  EXPECT_THAT([&] { read_progress(bad_cell, "a", 1); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  HasSubstr("line 3, column 'mean_return': 'abc' is not a number")));
  const fs::path gap = write_run("y", {"1,1600,-3,0.5,0,-1,0.5,0.01", "3,3200,-3,0.5,0,-1,0.5,0.01"});
  EXPECT_THAT([&] { read_progress(gap, "a", 1); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("line 3: epoch '3', expected 2")));
  const fs::path short_row = write_run("z", {"1,1600,-3"});
  EXPECT_THAT([&] { read_progress(short_row, "a", 1); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("line 2: 3 cells, the header has 8")));
  const RunProgress ok = read_progress(write_run("w", rows_of({-1})), "a", 1);
  EXPECT_THAT([&] { (void)ok.column("eval_collision"); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("no column 'eval_collision'")));
  // Runs with different columns (another task) do not aggregate silently.
  RunProgress other = ok;
  other.columns.back() = "eval_collision";
  other.path = "other";
  EXPECT_THAT(
      [&] {
        aggregate_curves({ok, other}, {"a"});
      },
      ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("its columns differ")));
}

}  // namespace
}  // namespace kerb::cli
