// The aggregation behind `kerb compare`: run folders' progress.csv files and final checkpoints in,
// learning curves over seeds (curves.csv), every final policy's evaluation on many episodes
// (final_eval.csv), per-algorithm summaries (summary.md, summary.json) and epochs to converge out.
// Functions of the files only, so they run alone on a finished comparison and in tests.
#pragma once

#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "kerb/algorithms/progress_column.hpp"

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

/// Whether the run's progress.csv has the column (older runs lack eval_return_se and eval_success_rate).
bool has_column(const RunProgress& run, const std::string& name);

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
/// Nor has a run whose improvement is lost in its noise: it converges only if
///   band (F - S) >= noise_sigmas sd_final / sqrt(window),
/// sd_final the sample standard deviation of the raw values over the last L epochs, so that the
/// band is at least noise_sigmas standard errors of the trailing mean at the end of the run.
struct ConvergenceRule {
  std::string column = algorithms::progress_column::mean_return;  ///< progress.csv column, higher is better
  int window = 5;                      ///< trailing moving-average width, epochs
  double band = 0.1;                   ///< share of the improvement F - S left to go
  double final_share = 0.1;            ///< share of the epochs that make the final level
  int final_min = 5;                   ///< at least this many epochs in the final level
  double noise_sigmas = 2.0;           ///< band (F - S) must reach this many noise units (0: no check)
};

/// The rule in words, for summary.md and summary.json.
std::string describe(const ConvergenceRule& rule);

/// The epoch at which the run converged by `rule`, or nothing when it did not.
std::optional<std::int64_t> epochs_to_converge(const RunProgress& run, const ConvergenceRule& rule);

/// Mean of a column over the run's last L epochs (L as in ConvergenceRule: the final level).
double final_level(const RunProgress& run, const std::string& column, const ConvergenceRule& rule);

/// Sample standard deviation (n - 1) of a column's finite values over the run's last L epochs
/// (0 with fewer than two): sd_final of ConvergenceRule.
double final_noise(const RunProgress& run, const std::string& column, const ConvergenceRule& rule);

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

/// One run of a comparison: its algorithm, seed and folder (DIR/runs/ALGO_seedS).
struct RunFolder {
  std::string algorithm;      ///< e.g. "pcpo"
  std::int64_t seed = 0;      ///< the run's seed
  std::filesystem::path dir;  ///< the run folder kerb train wrote
};

/// A run's final policy evaluated on many episodes: one row of DIR/final_eval.csv.
struct FinalEvaluation {
  std::string algorithm;     ///< the run's algorithm
  std::int64_t seed = 0;     ///< the run's seed
  int episodes = 0;          ///< evaluation episodes
  double mean_return = 0.0;  ///< mean undiscounted episode return
  double return_se = 0.0;    ///< standard error of mean_return: std of the returns / sqrt(episodes)
  double violations_per_episode = 0.0;  ///< lane departures or collisions per episode
  double success_rate = std::numeric_limits<double>::quiet_NaN();  ///< nan for lane keeping (no success)
};

/// Evaluates the mean action of RUN/checkpoints/final.kerbckpt on `episodes` starts drawn from
/// `seed`, on the run's own RUN/config.toml: the numbers of `kerb eval --checkpoint
/// RUN/checkpoints/final.kerbckpt --episodes N --seed S`. Throws std::runtime_error (or
/// sim::ConfigError) naming the file and the reason on a missing or unreadable config or checkpoint,
/// or a policy whose sizes do not fit the task.
FinalEvaluation evaluate_final_policy(const RunFolder& run, int episodes, std::uint64_t seed);

/// evaluate_final_policy() of every run, `threads` runs at once; results in the order of `runs`.
std::vector<FinalEvaluation> evaluate_final_policies(const std::vector<RunFolder>& runs, int episodes,
                                                     std::uint64_t seed, int threads);

/// final_eval.csv: algorithm,seed,episodes,mean_return,return_se,violations_per_episode,success_rate.
std::string final_eval_csv(const std::vector<FinalEvaluation>& evaluations);

/// Per-algorithm results of a comparison.
struct AlgorithmSummary {
  std::string algorithm;
  int runs = 0;
  Stats final_return;             ///< learners' mean episode return, final level (ConvergenceRule's L epochs)
  Stats final_eval_return;        ///< mean-action evaluation return, final level
  Stats final_risk;               ///< learners' risk estimate J_risk, final level
  std::vector<std::pair<std::string, Stats>> final_further_risks;  ///< per further constraint (the columns
                                                                   ///< risk_estimate_<name>): its J_risk, final level
  Stats final_beyond_linear_tyres;  ///< evaluation's share of steps beyond 0.4 g (lane keeping), final level
  Stats final_deviation;          ///< evaluation's mean |d| (lane keeping), final level; n = 0 otherwise
  Stats final_success_rate;       ///< learners' success_rate (add_rates), final level; n = 0 unless successes
  Stats final_eval_violations;    ///< evaluation's violations per episode (eval_violations), final level
  Stats final_eval_success_rate;  ///< evaluation's eval_success_rate, final level; n = 0 unless successes
                                  ///< (or for runs whose progress.csv predates the column)
  Stats policy_return;        ///< final policy's evaluation return (FinalEvaluation); n = 0 if not evaluated
  Stats policy_return_se;     ///< the per-run standard errors of policy_return's values
  Stats policy_violations;    ///< final policy's violations per episode
  Stats policy_success_rate;  ///< final policy's success rate; n = 0 unless successes
  Stats epochs_to_converge;   ///< over the runs that converged
  std::vector<std::optional<std::int64_t>> converged_at;  ///< per run, in seed order
  Stats violations;                 ///< total violations (departures, collisions) of the learners, per run
  std::int64_t violations_sum = 0;  ///< over every run
  Stats epochs_over_limit;          ///< per run: epochs whose risk estimate exceeded the limit
  Stats training_seconds;           ///< per run: sum of progress.csv's seconds
  Stats steps_per_second;           ///< per run: env steps / training seconds
  std::vector<std::int64_t> seeds;  ///< the runs' seeds
};

/// The summaries, algorithm by algorithm, from runs of the given algorithms and the final policies'
/// evaluations (empty: none; matched to the runs by algorithm and seed).
std::vector<AlgorithmSummary> summarize(const std::vector<RunProgress>& runs,
                                        const std::vector<std::string>& algorithms, const TaskColumns& task,
                                        const ConvergenceRule& rule,
                                        const std::vector<FinalEvaluation>& final_evaluations = {});

/// What kerb compare prints for a finished run after its name and time: its last epoch's return and
/// risk estimate (risk_for_display; labelled "last epoch", as the final values of summary.md are
/// means over several epochs) and its `violation_name` during learning.
std::string finished_run_summary(const RunProgress& run, const std::string& violation_name);

/// Facts of the whole comparison for the summary files.
struct ComparisonInfo {
  TaskColumns task;
  std::vector<std::string> algorithms;
  std::vector<std::int64_t> seeds;
  std::int64_t epochs = 0;
  double wall_seconds = 0.0;  ///< the comparison's wall time (nan when resumed or aggregated alone)
  int jobs = 0;               ///< runs at once
  int mpi_ranks = 1;          ///< MPI ranks that trained the runs (1: one process)
  std::string command;        ///< how it was run
  int eval_episodes = 0;  ///< evaluation episodes per epoch of every run (train.eval_episodes; 0: unknown)
  int final_eval_episodes = 0;        ///< episodes of the final policies' evaluation (0: not evaluated)
  std::uint64_t final_eval_seed = 1;  ///< seed of the final evaluation's starts (kerb eval's default)
};

/// summary.json.
std::string summary_json(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                         const ConvergenceRule& rule);
/// summary.md's contents as data, so that summary.md and report.html show the same cells.
struct SummaryTable {
  std::string title;                    ///< "kerb compare: TASK"
  std::string description;              ///< the sentence under the title: epochs, seeds, limit, wall time
  std::string command;                  ///< how the comparison was run
  std::vector<std::string> algorithms;  ///< the column heads, upper case
  struct Row {
    std::string label;               ///< what the row shows, plain text
    std::vector<std::string> cells;  ///< one per algorithm, plain text
  };
  std::vector<Row> rows;  ///< in summary.md's order
  std::string notes;      ///< the definitions under the table: Markdown with **bold** and `code` only
};

/// The summary table with its title, command and definitions.
SummaryTable summary_table(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                           const ConvergenceRule& rule);

/// summary.md: a table per algorithm with the definitions, readable on its own (summary_table in Markdown).
std::string summary_md(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                       const ConvergenceRule& rule);
/// summary.md from its table.
std::string summary_md(const SummaryTable& table);

/// What aggregate_comparison() wrote, for kerb compare's printout.
struct Aggregation {
  std::vector<AlgorithmSummary> summaries;      ///< per algorithm
  std::vector<FinalEvaluation> final_policies;  ///< per run, in the order of the runs; empty if skipped
  double final_eval_seconds = 0.0;              ///< wall time of the final evaluation, s
  SummaryTable table;                           ///< summary.md's table (report.html shows it too)
  std::string summary_md;                       ///< the text of summary.md
};

/// The whole aggregation of the comparison in `dir` from its runs (every one finished): reads their
/// progress.csv, evaluates their final policies on info.final_eval_episodes episodes from
/// info.final_eval_seed (`threads` at once; 0 episodes: none), and writes dir/curves.csv,
/// dir/final_eval.csv (removed when not evaluated, so that it never describes other policies),
/// dir/summary.json and dir/summary.md.
Aggregation aggregate_comparison(const std::filesystem::path& dir, const std::vector<RunFolder>& runs,
                                 const ComparisonInfo& info, const ConvergenceRule& rule, int threads);

}  // namespace kerb::cli
