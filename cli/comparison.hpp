// The aggregation behind `kerb compare`: run folders' progress.csv files in, learning curves over
// seeds (curves.csv), per-algorithm summaries (summary.md, summary.json) and epochs to converge out.
// Pure functions of the files, so they run alone on a finished comparison and in tests.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace kerb::cli {

/// One run's progress.csv (kerb train's): a column per quantity, a row per epoch.
struct RunProgress {
  std::string algorithm;                  ///< e.g. "pcpo"
  std::int64_t seed = 0;                  ///< the run's seed
  std::vector<std::string> columns;       ///< the header without "epoch", in file order
  std::vector<std::int64_t> epochs;       ///< 1, 2, ... (checked consecutive)
  std::vector<std::vector<double>> rows;  ///< rows[k][c]: epoch epochs[k], column columns[c]; nan if "nan"

  /// Index of a column; throws std::runtime_error naming the file and the column when absent.
  std::size_t column(const std::string& name) const;
  /// The values of one column over the epochs.
  std::vector<double> series(const std::string& name) const;
  std::string path;  ///< the file it was read from (for messages)
};

/// Reads RUN/progress.csv. Throws std::runtime_error naming the file, line and reason on a missing
/// file, a malformed header or row, or epochs that do not count 1, 2, 3, ...
RunProgress read_progress(const std::filesystem::path& csv, const std::string& algorithm, std::int64_t seed);

/// Appends the per-episode rates that progress.csv has as counts: success_rate = successes /
/// episodes and violations_per_episode = violations / episodes (nan in an epoch without a finished
/// episode). Columns that are missing are skipped.
void add_rates(RunProgress& run);

/// Mean, sample standard deviation (n - 1; 0 for one value), min and max of the finite values.
struct Stats {
  int n = 0;                                           ///< finite values counted
  double mean = 0.0, std = 0.0, min = 0.0, max = 0.0;  ///< nan when n = 0
};

/// Statistics of the finite entries of `values` (nan and inf are skipped).
Stats stats_of(const std::vector<double>& values);

/// "Epochs to converge", fixed before any result was looked at and applied to every algorithm and
/// task alike. On one run's column (the learners' mean episode return by default):
///   smoothed(e) = mean of the raw values of epochs max(1, e - window + 1) .. e;
///   final level F = mean of the raw values over the last L = max(final_min, ceil(final_share E))
///   epochs (all of them if fewer), start level S = the first finite raw value;
///   threshold T = F - band (F - S);
///   the run converged at the first epoch e from which smoothed(e') >= T for every e' >= e.
/// A run whose final level is not above its start (F <= S: it did not learn) has not converged.
struct ConvergenceRule {
  std::string column = "mean_return";  ///< progress.csv column, higher is better
  int window = 5;                      ///< trailing moving-average width, epochs
  double band = 0.1;                   ///< share of the improvement F - S left to go
  double final_share = 0.1;            ///< share of the epochs that make the final level
  int final_min = 5;                   ///< at least this many epochs in the final level
};

/// The rule in words, for summary.md and summary.json.
std::string describe(const ConvergenceRule& rule);

/// The epoch at which the run converged by `rule`, or nothing when it did not.
std::optional<std::int64_t> epochs_to_converge(const RunProgress& run, const ConvergenceRule& rule);

/// Mean of a column over the run's last L epochs (L as in ConvergenceRule: the final level).
double final_level(const RunProgress& run, const std::string& column, const ConvergenceRule& rule);

/// Learning curves over seeds: for each algorithm and epoch, Stats of every progress column.
struct Curves {
  std::vector<std::string> columns;  ///< the progress columns (common to all runs), without "epoch"
  struct Row {
    std::string algorithm;
    std::int64_t epoch = 0;
    int runs = 0;              ///< runs that reached this epoch
    std::vector<Stats> stats;  ///< one per column
  };
  std::vector<Row> rows;  ///< algorithm by algorithm (in the order given), epoch by epoch
};

/// Aggregates the runs of each algorithm (`algorithms` gives the order). Every run must have the
/// same columns (throws std::runtime_error naming the first run that differs).
Curves aggregate_curves(const std::vector<RunProgress>& runs, const std::vector<std::string>& algorithms);

/// curves.csv: algorithm,epoch,runs, then C_mean,C_std,C_min,C_max for every column C.
std::string curves_csv(const Curves& curves);

/// What the task's summary reports beside the generic columns.
struct TaskColumns {
  std::string task;              ///< "lane_keeping" or "intersection"
  std::string violation_name;    ///< "lane departures" or "collisions"
  std::string deviation_column;  ///< eval column of the task's deviation (lane keeping), or ""
  bool successes = false;        ///< whether a success (intersection: all three past) is the goal
  double risk_limit = 1.0;       ///< the safe limit d on J_risk
};

/// The task's columns for a task name (lane_keeping, intersection; others: generic).
TaskColumns task_columns(const std::string& task, double risk_limit);

/// Per-algorithm results of a comparison.
struct AlgorithmSummary {
  std::string algorithm;
  int runs = 0;
  Stats final_return;        ///< learners' mean episode return, final level (ConvergenceRule's L epochs)
  Stats final_eval_return;   ///< mean-action evaluation return, final level
  Stats final_risk;          ///< learners' risk estimate J_risk, final level
  Stats final_deviation;     ///< evaluation's mean |d| (lane keeping), final level; n = 0 otherwise
  Stats final_success_rate;  ///< learners' success_rate (add_rates), final level; n = 0 unless successes
  Stats epochs_to_converge;  ///< over the runs that converged
  std::vector<std::optional<std::int64_t>> converged_at;  ///< per run, in seed order
  Stats violations;                 ///< total violations (departures, collisions) of the learners, per run
  std::int64_t violations_sum = 0;  ///< over every run
  Stats epochs_over_limit;          ///< per run: epochs whose risk estimate exceeded the limit
  Stats training_seconds;           ///< per run: sum of progress.csv's seconds
  Stats steps_per_second;           ///< per run: env steps / training seconds
  std::vector<std::int64_t> seeds;  ///< the runs' seeds
};

/// The summaries, algorithm by algorithm, from runs of the given algorithms.
std::vector<AlgorithmSummary> summarize(const std::vector<RunProgress>& runs,
                                        const std::vector<std::string>& algorithms, const TaskColumns& task,
                                        const ConvergenceRule& rule);

/// Facts of the whole comparison for the summary files.
struct ComparisonInfo {
  TaskColumns task;
  std::vector<std::string> algorithms;
  std::vector<std::int64_t> seeds;
  std::int64_t epochs = 0;
  double wall_seconds = 0.0;  ///< the comparison's wall time (nan when resumed or aggregated alone)
  int jobs = 0;               ///< runs at once
  std::string command;        ///< how it was run
};

/// summary.json.
std::string summary_json(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                         const ConvergenceRule& rule);
/// summary.md: a table per algorithm with the definitions, readable on its own.
std::string summary_md(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                       const ConvergenceRule& rule);

}  // namespace kerb::cli
