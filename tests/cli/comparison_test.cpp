// kerb compare's aggregation on synthetic run folders, against values computed by hand.
#include "comparison.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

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
  EXPECT_EQ(*epochs_to_converge(run, rule), 9);

  // A wider band (half the improvement, T = -53): epoch 6's mean -42 already holds it; epoch 5's -60 does
  // not.
  ConvergenceRule wide;
  wide.band = 0.5;
  EXPECT_EQ(*epochs_to_converge(run, wide), 6);

  // A run that ends below where it started has not converged.
  const RunProgress worse = read_progress(write_run("b", rows_of({-10, -20, -30, -40, -50, -60})), "b", 1);
  EXPECT_FALSE(epochs_to_converge(worse, rule).has_value());

  // A run that improves and then collapses: the collapse drags the final level down (F = -48,
  // T = -53.2); the trailing mean of epochs 1-2 (-55) is below it, that of 1-3 (-40) above.
  const RunProgress collapse =
      read_progress(write_run("c", rows_of({-100, -10, -10, -10, -10, -10, -10, -10, -10, -200})), "c", 1);
  EXPECT_EQ(*epochs_to_converge(collapse, rule), 3);
  EXPECT_THAT(describe(rule), HasSubstr("5-epoch trailing mean of 'mean_return'"));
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
  EXPECT_THAT(md, HasSubstr("| converged at, per seed | 9, never |"));
  EXPECT_THAT(md, HasSubstr("lane departures during learning, all runs | 20 |"));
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
