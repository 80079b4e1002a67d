// kerb compare's aggregation (see comparison.hpp).
#include "comparison.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <utility>

#include "commands.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "tasks.hpp"

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
namespace column = algorithms::progress_column;
// The rates add_rates() derives from the counts.
constexpr const char* kSuccessRate = "success_rate";
constexpr const char* kViolationsPerEpisode = "violations_per_episode";

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

// A CSV cell as a number: "nan" (any case) is nan; anything else must parse whole.
bool parse_cell(const std::string& cell, double& value) {
  if (cell == "nan" || cell == "NaN" || cell == "-nan") {
    value = kNan;
    return true;
  }
  if (cell.empty()) return false;
  errno = 0;
  char* end = nullptr;
  value = std::strtod(cell.c_str(), &end);
  return errno == 0 && end == cell.c_str() + cell.size();
}

// The last L epochs of a run of E epochs: L = max(final_min, ceil(final_share E)), at most E.
std::size_t final_count(std::size_t epochs, const ConvergenceRule& rule) {
  const auto share = static_cast<std::size_t>(std::ceil(rule.final_share * static_cast<double>(epochs)));
  return std::min(epochs, std::max(static_cast<std::size_t>(std::max(rule.final_min, 1)), share));
}

double mean_finite(const std::vector<double>& v, std::size_t begin, std::size_t end) {
  double sum = 0.0;
  int n = 0;
  for (std::size_t k = begin; k < end; ++k) {
    if (std::isfinite(v[k])) {
      sum += v[k];
      ++n;
    }
  }
  return n > 0 ? sum / n : kNan;
}

// The final level of a column the run may lack (older progress files): nan without it.
double final_level_if_present(const RunProgress& run, const std::string& column,
                              const ConvergenceRule& rule) {
  return has_column(run, column) ? final_level(run, column, rule) : kNan;
}

std::string json_number(double v) {
  return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string("null");
}

std::string json_stats(const Stats& s) {
  return fmt::format(R"({{"n": {}, "mean": {}, "std": {}, "min": {}, "max": {}}})", s.n, json_number(s.mean),
                     json_number(s.std), json_number(s.min), json_number(s.max));
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// "mean (min to max)" with `digits` decimals, "–" without values.
std::string md_stats(const Stats& s, int digits) {
  if (s.n == 0) return "–";
  if (s.n == 1) return fmt::format("{:.{}f}", s.mean, digits);
  return fmt::format("{:.{}f} ({:.{}f} to {:.{}f})", s.mean, digits, s.min, digits, s.max, digits);
}

// A risk estimate's statistics as summary.md shows them: mean, min and max by risk_for_display.
Stats displayed_risk(Stats s) {
  s.mean = risk_for_display(s.mean);
  s.min = risk_for_display(s.min);
  s.max = risk_for_display(s.max);
  return s;
}

std::string upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  return s;
}

}  // namespace

bool has_column(const RunProgress& run, const std::string& name) {
  return std::find(run.columns.begin(), run.columns.end(), name) != run.columns.end();
}

std::size_t RunProgress::column(const std::string& name) const {
  const auto it = std::find(columns.begin(), columns.end(), name);
  if (it == columns.end())
    throw std::runtime_error(fmt::format("progress file '{}': no column '{}'", path, name));
  return static_cast<std::size_t>(it - columns.begin());
}

std::vector<double> RunProgress::series(const std::string& name) const {
  const std::size_t c = column(name);
  std::vector<double> out;
  out.reserve(rows.size());
  for (const auto& row : rows) out.push_back(row[c]);
  return out;
}

RunProgress read_progress(const std::filesystem::path& csv, const std::string& algorithm, std::int64_t seed) {
  RunProgress run;
  run.algorithm = algorithm;
  run.seed = seed;
  run.path = csv.string();
  std::ifstream in(csv);
  if (!in) throw std::runtime_error(fmt::format("progress file '{}': cannot open", run.path));
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(fmt::format("progress file '{}': empty", run.path));
  std::vector<std::string> header = split(line);
  if (header.size() < 2 || header[0] != column::epoch)
    throw std::runtime_error(fmt::format(
        "progress file '{}', line 1: the header must start with 'epoch' and name a column", run.path));
  run.columns.assign(header.begin() + 1, header.end());
  for (std::size_t line_no = 2; std::getline(in, line); ++line_no) {
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    if (cells.size() != header.size())
      throw std::runtime_error(fmt::format("progress file '{}', line {}: {} cells, the header has {}",
                                           run.path, line_no, cells.size(), header.size()));
    double epoch = 0.0;
    if (!parse_cell(cells[0], epoch) || epoch != static_cast<double>(run.epochs.size() + 1))
      throw std::runtime_error(fmt::format("progress file '{}', line {}: epoch '{}', expected {}", run.path,
                                           line_no, cells[0], run.epochs.size() + 1));
    std::vector<double> row(run.columns.size());
    for (std::size_t c = 0; c < row.size(); ++c) {
      if (!parse_cell(cells[c + 1], row[c]))
        throw std::runtime_error(fmt::format("progress file '{}', line {}, column '{}': '{}' is not a number",
                                             run.path, line_no, run.columns[c], cells[c + 1]));
    }
    run.epochs.push_back(static_cast<std::int64_t>(epoch));
    run.rows.push_back(std::move(row));
  }
  if (run.rows.empty()) throw std::runtime_error(fmt::format("progress file '{}': no epoch", run.path));
  return run;
}

void add_rates(RunProgress& run) {
  const auto has = [&](const char* name) { return has_column(run, name); };
  if (!has(column::episodes)) return;
  const std::size_t episodes = run.column(column::episodes);
  for (const auto& [count, rate] : {std::pair{column::successes, kSuccessRate},
                                    std::pair{column::violations, kViolationsPerEpisode}}) {
    if (!has(count) || has(rate)) continue;
    const std::size_t c = run.column(count);
    run.columns.emplace_back(rate);
    for (auto& row : run.rows) row.push_back(row[episodes] > 0.0 ? row[c] / row[episodes] : kNan);
  }
}

Stats stats_of(const std::vector<double>& values) {
  Stats s;
  double sum = 0.0;
  s.min = std::numeric_limits<double>::infinity();
  s.max = -std::numeric_limits<double>::infinity();
  for (const double v : values) {
    if (!std::isfinite(v)) continue;
    ++s.n;
    sum += v;
    s.min = std::min(s.min, v);
    s.max = std::max(s.max, v);
  }
  if (s.n == 0) return {0, kNan, kNan, kNan, kNan};
  s.mean = sum / s.n;
  double ss = 0.0;
  for (const double v : values)
    if (std::isfinite(v)) ss += (v - s.mean) * (v - s.mean);
  s.std = s.n > 1 ? std::sqrt(ss / (s.n - 1)) : 0.0;
  return s;
}

std::string describe(const ConvergenceRule& r) {
  std::string text = fmt::format(
      "the first epoch from which the {}-epoch trailing mean of '{}' stays at or above F - {:g} (F - S) "
      "until the end, where F (the final level) is the mean of the last max({}, {:g}% of the epochs) "
      "epochs and S the first epoch's value; a run whose F is not above S has not converged",
      r.window, r.column, r.band, r.final_min, 100.0 * r.final_share);
  if (r.noise_sigmas > 0.0)
    text += fmt::format(
        ", nor has a run whose improvement is within its noise: it needs {0:g} (F - S) >= {1:g} sd / "
        "sqrt({2}), sd the sample standard deviation of the raw values over those last epochs (the band "
        "is at least {1:g} standard errors of the {2}-epoch trailing mean)",
        r.band, r.noise_sigmas, r.window);
  return text;
}

double final_level(const RunProgress& run, const std::string& column, const ConvergenceRule& rule) {
  const std::vector<double> v = run.series(column);
  return mean_finite(v, v.size() - final_count(v.size(), rule), v.size());
}

double final_noise(const RunProgress& run, const std::string& column, const ConvergenceRule& rule) {
  const std::vector<double> v = run.series(column);
  const std::vector<double> last(v.end() - static_cast<std::ptrdiff_t>(final_count(v.size(), rule)), v.end());
  return stats_of(last).std;  // 0 for one finite value; nan (no check possible) for none
}

std::optional<std::int64_t> epochs_to_converge(const RunProgress& run, const ConvergenceRule& rule) {
  const std::vector<double> v = run.series(rule.column);
  const std::size_t n = v.size();
  const double final = final_level(run, rule.column, rule);
  double start = kNan;
  for (const double x : v) {
    if (std::isfinite(x)) {
      start = x;
      break;
    }
  }
  if (!std::isfinite(final) || !std::isfinite(start) || final <= start) return std::nullopt;
  const auto window = static_cast<std::size_t>(std::max(rule.window, 1));
  // The band must stand out of the noise of the trailing mean at the end of the run; otherwise the
  // epoch found below is where the noise last dipped, not where the run converged.
  const double noise =
      rule.noise_sigmas * final_noise(run, rule.column, rule) / std::sqrt(static_cast<double>(window));
  if (rule.noise_sigmas > 0.0 && !(rule.band * (final - start) >= noise)) return std::nullopt;
  const double threshold = final - rule.band * (final - start);
  // Walk back from the last epoch while the smoothed value holds the threshold.
  std::optional<std::int64_t> converged;
  for (std::size_t k = n; k-- > 0;) {
    const double smoothed = mean_finite(v, k + 1 >= window ? k + 1 - window : 0, k + 1);
    if (!(smoothed >= threshold)) break;  // nan (no finite value in the window) breaks too
    converged = run.epochs[k];
  }
  return converged;
}

FinalEvaluation evaluate_final_policy(const RunFolder& run, int episodes, std::uint64_t seed) {
  const fs::path config_file = run.dir / "config.toml";
  const fs::path checkpoint_file = run.dir / "checkpoints" / "final.kerbckpt";
  if (!fs::exists(config_file))
    throw std::runtime_error(fmt::format(
        "run {} seed {}: '{}' is missing (the final policy is evaluated on its run's configuration)",
        run.algorithm, run.seed, config_file.string()));
  // As kerb eval --checkpoint: the run's config.toml, every key of it read and checked.
  sim::Config config = load_config_for(PresetOptions{}, checkpoint_file.string());
  const std::unique_ptr<Task> task = load_task(config);
  read_training_keys(config);
  config.check_all_used();
  const agents::Checkpoint checkpoint = agents::load_checkpoint(checkpoint_file);
  const auto probe = task->make_env(0, 1);
  const auto& policy = checkpoint.policy;
  if (policy.observation_dim() != static_cast<Eigen::Index>(probe->spec().observation_dim()) ||
      policy.action_dim() != static_cast<Eigen::Index>(probe->spec().action_dim()))
    throw std::runtime_error(
        fmt::format("checkpoint '{}': its policy has {} observations and {} actions, the task {} and {}",
                    checkpoint_file.string(), policy.observation_dim(), policy.action_dim(),
                    probe->spec().observation_dim(), probe->spec().action_dim()));
  const PolicyEvaluation ev = task->evaluate(mean_action_policy(checkpoint), episodes, seed);
  FinalEvaluation out;
  out.algorithm = run.algorithm;
  out.seed = run.seed;
  out.episodes = ev.episodes;
  out.mean_return = ev.mean_return;
  out.return_se = ev.episodes > 0 ? ev.std_return / std::sqrt(static_cast<double>(ev.episodes)) : kNan;
  out.violations_per_episode = ev.violations_per_episode;
  out.success_rate = ev.success_rate;
  return out;
}

std::vector<FinalEvaluation> evaluate_final_policies(const std::vector<RunFolder>& runs, int episodes,
                                                     std::uint64_t seed, int threads) {
  std::vector<FinalEvaluation> out(runs.size());
  if (runs.empty()) return out;
  // Every run has its own task, checkpoint and policy workspace: the runs share nothing.
  agents::ThreadPool pool(std::clamp(threads, 1, static_cast<int>(runs.size())));
  pool.parallel_for(runs.size(),
                    [&](std::size_t k) { out[k] = evaluate_final_policy(runs[k], episodes, seed); });
  return out;
}

std::string final_eval_csv(const std::vector<FinalEvaluation>& evaluations) {
  std::string out = "algorithm,seed,episodes,mean_return,return_se,violations_per_episode,success_rate\n";
  for (const auto& e : evaluations)
    out += fmt::format("{},{},{},{},{},{},{}\n", e.algorithm, e.seed, e.episodes,
                       format_number(e.mean_return), format_number(e.return_se),
                       format_number(e.violations_per_episode), format_number(e.success_rate));
  return out;
}

Curves aggregate_curves(const std::vector<RunProgress>& runs, const std::vector<std::string>& algorithms) {
  Curves curves;
  if (runs.empty()) return curves;
  curves.columns = runs.front().columns;
  for (const auto& r : runs) {
    if (r.columns != curves.columns)
      throw std::runtime_error(fmt::format("progress file '{}': its columns differ from those of '{}'",
                                           r.path, runs.front().path));
  }
  for (const auto& algorithm : algorithms) {
    std::size_t longest = 0;
    for (const auto& r : runs)
      if (r.algorithm == algorithm) longest = std::max(longest, r.rows.size());
    for (std::size_t k = 0; k < longest; ++k) {
      Curves::Row row;
      row.algorithm = algorithm;
      row.epoch = static_cast<std::int64_t>(k + 1);
      std::vector<std::vector<double>> values(curves.columns.size());
      for (const auto& r : runs) {
        if (r.algorithm != algorithm || k >= r.rows.size()) continue;
        ++row.runs;
        for (std::size_t c = 0; c < values.size(); ++c) values[c].push_back(r.rows[k][c]);
      }
      for (const auto& v : values) row.stats.push_back(stats_of(v));
      curves.rows.push_back(std::move(row));
    }
  }
  return curves;
}

std::string curves_csv(const Curves& curves) {
  std::string out = "algorithm,epoch,runs";
  for (const auto& c : curves.columns) out += fmt::format(",{0}_mean,{0}_std,{0}_min,{0}_max", c);
  out += '\n';
  auto num = [](double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string("nan"); };
  for (const auto& row : curves.rows) {
    out += fmt::format("{},{},{}", row.algorithm, row.epoch, row.runs);
    for (const auto& s : row.stats)
      out += fmt::format(",{},{},{},{}", num(s.mean), num(s.std), num(s.min), num(s.max));
    out += '\n';
  }
  return out;
}

TaskColumns task_columns(const std::string& task, double risk_limit) {
  if (task == "lane_keeping")
    return {task, "lane departures", column::eval_metric(sim::LaneKeepingEnv::kAbsLateralMetric), false,
            risk_limit};
  if (task == "intersection") return {task, "collisions", "", true, risk_limit};
  return {task, "violations", "", false, risk_limit};
}

std::string finished_run_summary(const RunProgress& run, const std::string& violation_name) {
  const auto& last = run.rows.back();
  std::int64_t violations = 0;
  for (const double v : run.series(column::violations)) violations += std::isfinite(v) ? std::llround(v) : 0;
  // "Last epoch", not "final": summary.md's final values are means over the last epochs.
  return fmt::format("last epoch: return {:9.2f}, risk {:7.3f} | {} during learning {}",
                     last[run.column(column::mean_return)], risk_for_display(last[run.column(column::risk_estimate)]),
                     violation_name, violations);
}

std::vector<AlgorithmSummary> summarize(const std::vector<RunProgress>& runs,
                                        const std::vector<std::string>& algorithms, const TaskColumns& task,
                                        const ConvergenceRule& rule,
                                        const std::vector<FinalEvaluation>& final_evaluations) {
  std::map<std::pair<std::string, std::int64_t>, const FinalEvaluation*> evaluated;
  for (const auto& e : final_evaluations) evaluated[{e.algorithm, e.seed}] = &e;
  std::vector<AlgorithmSummary> out;
  for (const auto& algorithm : algorithms) {
    AlgorithmSummary s;
    s.algorithm = algorithm;
    std::vector<double> ret, eval_ret, risk, dev, success, eval_viol, eval_success, conv, viol, over, secs,
        sps;
    std::vector<double> policy_ret, policy_se, policy_viol, policy_success, beyond;
    std::vector<std::pair<std::string, std::vector<double>>> further;
    for (const auto& r : runs) {
      if (r.algorithm != algorithm) continue;
      ++s.runs;
      s.seeds.push_back(r.seed);
      ret.push_back(final_level(r, column::mean_return, rule));
      eval_ret.push_back(final_level(r, column::eval_return, rule));
      risk.push_back(final_level(r, column::risk_estimate, rule));
      for (const std::string& further_column : r.columns) {  // the further constraints' J_risk, by name
        const std::string_view prefix = column::further_risk_estimate_prefix;
        if (further_column.rfind(prefix, 0) != 0) continue;
        const std::string name = further_column.substr(prefix.size());
        auto it = std::find_if(further.begin(), further.end(), [&](const auto& f) { return f.first == name; });
        if (it == further.end()) it = further.insert(further.end(), {name, {}});
        it->second.push_back(final_level(r, further_column, rule));
      }
      if (const std::string beyond_column = column::eval_metric(sim::LaneKeepingEnv::kBeyondLinearTyresMetric);
          has_column(r, beyond_column))
        beyond.push_back(final_level(r, beyond_column, rule));
      if (!task.deviation_column.empty()) dev.push_back(final_level(r, task.deviation_column, rule));
      if (task.successes) success.push_back(final_level(r, kSuccessRate, rule));
      eval_viol.push_back(final_level_if_present(r, column::eval_violations, rule));
      if (task.successes) eval_success.push_back(final_level_if_present(r, column::eval_success_rate, rule));
      if (const auto it = evaluated.find({r.algorithm, r.seed}); it != evaluated.end()) {
        policy_ret.push_back(it->second->mean_return);
        policy_se.push_back(it->second->return_se);
        policy_viol.push_back(it->second->violations_per_episode);
        if (task.successes) policy_success.push_back(it->second->success_rate);
      }
      const auto at = epochs_to_converge(r, rule);
      s.converged_at.push_back(at);
      if (at) conv.push_back(static_cast<double>(*at));
      double total = 0.0, seconds = 0.0;
      int over_limit = 0;
      for (const double v : r.series(column::violations)) total += std::isfinite(v) ? v : 0.0;
      for (const double v : r.series(column::risk_estimate))
        over_limit += (std::isfinite(v) && v > task.risk_limit);
      for (const double v : r.series(column::seconds)) seconds += std::isfinite(v) ? v : 0.0;
      viol.push_back(total);
      s.violations_sum += static_cast<std::int64_t>(std::llround(total));
      over.push_back(over_limit);
      secs.push_back(seconds);
      const double steps = r.series(column::env_steps).back();
      sps.push_back(seconds > 0.0 ? steps / seconds : kNan);
    }
    s.final_return = stats_of(ret);
    s.final_eval_return = stats_of(eval_ret);
    s.final_risk = stats_of(risk);
    for (const auto& [name, values] : further) s.final_further_risks.emplace_back(name, stats_of(values));
    s.final_beyond_linear_tyres = stats_of(beyond);
    s.final_deviation = stats_of(dev);
    s.final_success_rate = stats_of(success);
    s.final_eval_violations = stats_of(eval_viol);
    s.final_eval_success_rate = stats_of(eval_success);
    s.policy_return = stats_of(policy_ret);
    s.policy_return_se = stats_of(policy_se);
    s.policy_violations = stats_of(policy_viol);
    s.policy_success_rate = stats_of(policy_success);
    s.epochs_to_converge = stats_of(conv);
    s.violations = stats_of(viol);
    s.epochs_over_limit = stats_of(over);
    s.training_seconds = stats_of(secs);
    s.steps_per_second = stats_of(sps);
    out.push_back(std::move(s));
  }
  return out;
}

std::string summary_json(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                         const ConvergenceRule& rule) {
  std::string out = "{\n";
  out += fmt::format("  \"task\": {},\n", json_string(info.task.task));
  out += "  \"algorithms\": [";
  for (std::size_t k = 0; k < info.algorithms.size(); ++k)
    out += (k ? ", " : "") + json_string(info.algorithms[k]);
  out += "],\n  \"seeds\": [";
  for (std::size_t k = 0; k < info.seeds.size(); ++k)
    out += fmt::format("{}{}", k ? ", " : "", info.seeds[k]);
  out += "],\n";
  out += fmt::format("  \"epochs\": {},\n  \"risk_limit\": {},\n  \"violation_name\": {},\n", info.epochs,
                     json_number(info.task.risk_limit), json_string(info.task.violation_name));
  out += fmt::format("  \"wall_seconds\": {},\n  \"jobs\": {},\n  \"mpi_ranks\": {},\n  \"command\": {},\n",
                     json_number(info.wall_seconds), info.jobs, info.mpi_ranks, json_string(info.command));
  out += fmt::format(
      "  \"eval_episodes_per_epoch\": {},\n  \"final_policy_evaluation\": {{\"episodes\": {}, \"seed\": "
      "{}}},\n",
      info.eval_episodes, info.final_eval_episodes, info.final_eval_seed);
  out += fmt::format(
      "  \"convergence\": {{\"column\": {}, \"window\": {}, \"band\": {}, \"final_share\": {}, "
      "\"final_min\": {}, \"noise_sigmas\": {}, "
      "\"definition\": {}}},\n",
      json_string(rule.column), rule.window, json_number(rule.band), json_number(rule.final_share),
      rule.final_min, json_number(rule.noise_sigmas), json_string(describe(rule)));
  out += "  \"results\": {\n";
  for (std::size_t k = 0; k < summaries.size(); ++k) {
    const AlgorithmSummary& s = summaries[k];
    std::string per_seed;
    for (std::size_t i = 0; i < s.converged_at.size(); ++i)
      per_seed +=
          fmt::format("{}{}", i ? ", " : "", s.converged_at[i] ? std::to_string(*s.converged_at[i]) : "null");
    out += fmt::format("    {}: {{\n", json_string(s.algorithm));
    out += fmt::format("      \"runs\": {},\n", s.runs);
    out += fmt::format("      \"final_return\": {},\n", json_stats(s.final_return));
    out += fmt::format("      \"final_eval_return\": {},\n", json_stats(s.final_eval_return));
    out += fmt::format("      \"final_risk\": {},\n", json_stats(s.final_risk));
    for (const auto& [name, stats] : s.final_further_risks)
      out += fmt::format("      {}: {},\n", json_string("final_risk_" + name), json_stats(stats));
    if (s.final_beyond_linear_tyres.n > 0)
      out += fmt::format("      \"final_eval_beyond_linear_tyres\": {},\n", json_stats(s.final_beyond_linear_tyres));
    if (!info.task.deviation_column.empty())
      out += fmt::format("      \"final_deviation_m\": {},\n", json_stats(s.final_deviation));
    if (info.task.successes)
      out += fmt::format("      \"final_success_rate\": {},\n", json_stats(s.final_success_rate));
    out += fmt::format("      \"final_eval_violations_per_episode\": {},\n",
                       json_stats(s.final_eval_violations));
    if (info.task.successes)
      out += fmt::format("      \"final_eval_success_rate\": {},\n", json_stats(s.final_eval_success_rate));
    if (info.final_eval_episodes > 0) {
      out += fmt::format(
          "      \"final_policy\": {{\"return\": {}, \"return_se\": {}, \"violations_per_episode\": {}",
          json_stats(s.policy_return), json_stats(s.policy_return_se), json_stats(s.policy_violations));
      if (info.task.successes)
        out += fmt::format(", \"success_rate\": {}", json_stats(s.policy_success_rate));
      out += "},\n";
    }
    out += fmt::format("      \"epochs_to_converge\": {},\n", json_stats(s.epochs_to_converge));
    out += fmt::format("      \"converged_at\": [{}],\n", per_seed);
    out += fmt::format("      \"violations\": {},\n", json_stats(s.violations));
    out += fmt::format("      \"violations_total\": {},\n", s.violations_sum);
    out += fmt::format("      \"epochs_over_risk_limit\": {},\n", json_stats(s.epochs_over_limit));
    out += fmt::format("      \"training_seconds\": {},\n", json_stats(s.training_seconds));
    out += fmt::format("      \"steps_per_second\": {}\n", json_stats(s.steps_per_second));
    out += fmt::format("    }}{}\n", k + 1 < summaries.size() ? "," : "");
  }
  out += "  }\n}\n";
  return out;
}

SummaryTable summary_table(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                           const ConvergenceRule& rule) {
  SummaryTable t;
  std::string seeds;
  for (std::size_t k = 0; k < info.seeds.size(); ++k)
    seeds += fmt::format("{}{}", k ? ", " : "", info.seeds[k]);
  t.title = fmt::format("kerb compare: {}", info.task.task);
  t.description = fmt::format("{} epochs, seeds {}, risk limit {:g}.", info.epochs, seeds, info.task.risk_limit);
  if (std::isfinite(info.wall_seconds))
    t.description += fmt::format(" Wall time {:.1f} s with {} runs at once{}.", info.wall_seconds, info.jobs,
                                 info.mpi_ranks > 1 ? fmt::format(" on {} MPI ranks", info.mpi_ranks) : "");
  t.command = info.command;
  for (const auto& s : summaries) t.algorithms.push_back(upper(s.algorithm));
  const bool deviation = !info.task.deviation_column.empty();
  auto line = [&](const std::string& label, auto cell) {
    SummaryTable::Row row{label, {}};
    for (const auto& s : summaries) row.cells.push_back(cell(s));
    t.rows.push_back(std::move(row));
  };
  line("runs", [](const AlgorithmSummary& s) { return std::to_string(s.runs); });
  line("final return (learners)", [](const AlgorithmSummary& s) { return md_stats(s.final_return, 2); });
  line("final evaluation return (mean action)",
       [](const AlgorithmSummary& s) { return md_stats(s.final_eval_return, 2); });
  line("final risk estimate J_risk",
       [](const AlgorithmSummary& s) { return md_stats(displayed_risk(s.final_risk), 3); });
  // The further constraints (one row each, in the first summary's order) and the model's validity.
  if (!summaries.empty()) {
    for (std::size_t k = 0; k < summaries.front().final_further_risks.size(); ++k) {
      const std::string name = summaries.front().final_further_risks[k].first;
      line("final risk estimate J_risk of " + name, [&](const AlgorithmSummary& s) {
        for (const auto& [n, stats] : s.final_further_risks)
          if (n == name) return md_stats(displayed_risk(stats), 3);
        return std::string("–");
      });
    }
    if (summaries.front().final_beyond_linear_tyres.n > 0)
      line("final evaluation share of steps beyond 0.4 g",
           [](const AlgorithmSummary& s) { return md_stats(s.final_beyond_linear_tyres, 4); });
  }
  if (deviation)
    line("final evaluation mean |d| (m)",
         [](const AlgorithmSummary& s) { return md_stats(s.final_deviation, 4); });
  if (info.task.successes)
    line("final success rate (learners' episodes)",
         [](const AlgorithmSummary& s) { return md_stats(s.final_success_rate, 3); });
  line(fmt::format("final evaluation {} per episode", info.task.violation_name),
       [](const AlgorithmSummary& s) { return md_stats(s.final_eval_violations, 3); });
  if (info.task.successes)
    line("final evaluation success rate",
         [](const AlgorithmSummary& s) { return md_stats(s.final_eval_success_rate, 3); });
  if (info.final_eval_episodes > 0) {
    const std::string policy = fmt::format("final policy over {} episodes:", info.final_eval_episodes);
    line(policy + " return", [](const AlgorithmSummary& s) { return md_stats(s.policy_return, 2); });
    line(policy + " standard error of a run's return",
         [](const AlgorithmSummary& s) { return md_stats(s.policy_return_se, 3); });
    line(fmt::format("{} {} per episode", policy, info.task.violation_name),
         [](const AlgorithmSummary& s) { return md_stats(s.policy_violations, 4); });
    if (info.task.successes)
      line(policy + " success rate",
           [](const AlgorithmSummary& s) { return md_stats(s.policy_success_rate, 3); });
  }
  line("epochs to converge (runs that converged)", [](const AlgorithmSummary& s) {
    int converged = 0;
    for (const auto& c : s.converged_at) converged += c.has_value();
    return fmt::format("{} ({} of {})",
                       converged > 0 ? md_stats(s.epochs_to_converge, 1) : "did not converge", converged,
                       s.runs);
  });
  line("converged at, per seed", [](const AlgorithmSummary& s) {
    std::string cell;
    for (std::size_t i = 0; i < s.converged_at.size(); ++i)
      cell +=
          fmt::format("{}{}", i ? ", " : "", s.converged_at[i] ? std::to_string(*s.converged_at[i]) : "n.c.");
    return cell;
  });
  line(info.task.violation_name + " during learning, per run",
       [](const AlgorithmSummary& s) { return md_stats(s.violations, 1); });
  line(info.task.violation_name + " during learning, all runs",
       [](const AlgorithmSummary& s) { return std::to_string(s.violations_sum); });
  line("epochs with J_risk above the limit, per run",
       [](const AlgorithmSummary& s) { return md_stats(s.epochs_over_limit, 1); });
  line("training time per run (s)",
       [](const AlgorithmSummary& s) { return md_stats(s.training_seconds, 1); });
  line("env steps/s per run", [](const AlgorithmSummary& s) { return md_stats(s.steps_per_second, 0); });
  const std::string per_epoch = info.eval_episodes > 0 ? fmt::format("{} fixed starts", info.eval_episodes)
                                                       : std::string("fixed starts");
  t.notes = fmt::format(
      "Cells are the mean over seeds with (min to max); \"–\": no value (e.g. a column that an older "
      "run's progress.csv lacks). A final value is the mean of a run's last max({}, {:g}% of the epochs) "
      "epochs. **Epochs to converge**: {}; \"n.c.\": did not converge. Learners' quantities come from the "
      "learners' own episodes during training; evaluation quantities from the mean action on {} after "
      "each epoch, per episode (success: the episode terminated with no violation). ",
      rule.final_min, 100.0 * rule.final_share, describe(rule), per_epoch);
  if (info.final_eval_episodes > 0)
    t.notes += fmt::format(
        "**Final policy**: every run's `checkpoints/final.kerbckpt`, its mean action on {0} episodes whose "
        "starts are drawn from seed {1}, the numbers of `kerb eval --checkpoint "
        "runs/ALGO_seedS/checkpoints/final.kerbckpt --episodes {0}` (per run: `final_eval.csv`); a run's "
        "standard error is the standard deviation of its episode returns / sqrt({0}), and the cell is its "
        "mean (min to max) over seeds: the evaluation's own noise, while the seeds' spread is the return's "
        "min to max. ",
        info.final_eval_episodes, info.final_eval_seed);
  else
    t.notes += "The final policies were not evaluated (`--final-eval-episodes 0`). ";
  t.notes += "Per-epoch curves over seeds: `curves.csv`; figures: `figures/`; every run's folder: `runs/`.";
  return t;
}

std::string summary_md(const ComparisonInfo& info, const std::vector<AlgorithmSummary>& summaries,
                       const ConvergenceRule& rule) {
  return summary_md(summary_table(info, summaries, rule));
}

std::string summary_md(const SummaryTable& t) {
  auto cell = [](const std::string& text) {  // a '|' would end the Markdown cell
    std::string out;
    for (const char c : text) out += c == '|' ? std::string("\\|") : std::string(1, c);
    return out;
  };
  std::string out = fmt::format("# {}\n\n{}\n\nCommand: `{}`\n\n| | ", t.title, t.description, t.command);
  for (const auto& a : t.algorithms) out += a + " | ";
  out += "\n|---|";
  for (std::size_t k = 0; k < t.algorithms.size(); ++k) out += "---|";
  out += '\n';
  for (const auto& row : t.rows) {
    out += "| " + cell(row.label) + " | ";
    for (const auto& c : row.cells) out += cell(c) + " | ";
    out += '\n';
  }
  return out + "\n" + t.notes + "\n";
}

Aggregation aggregate_comparison(const fs::path& dir, const std::vector<RunFolder>& runs,
                                 const ComparisonInfo& info, const ConvergenceRule& rule, int threads) {
  // Every progress file is read (and checked) before the evaluation spends any time.
  std::vector<RunProgress> progress;
  for (const auto& r : runs) {
    progress.push_back(read_progress(r.dir / "progress.csv", r.algorithm, r.seed));
    add_rates(progress.back());
  }
  Aggregation out;
  const fs::path final_eval = dir / "final_eval.csv";
  if (info.final_eval_episodes > 0) {
    const auto start = std::chrono::steady_clock::now();
    out.final_policies =
        evaluate_final_policies(runs, info.final_eval_episodes, info.final_eval_seed, threads);
    out.final_eval_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    write_file(final_eval, final_eval_csv(out.final_policies));
  } else {
    fs::remove(final_eval);
  }
  out.summaries = summarize(progress, info.algorithms, info.task, rule, out.final_policies);
  write_file(dir / "curves.csv", curves_csv(aggregate_curves(progress, info.algorithms)));
  write_file(dir / "summary.json", summary_json(info, out.summaries, rule));
  out.table = summary_table(info, out.summaries, rule);
  out.summary_md = summary_md(out.table);
  write_file(dir / "summary.md", out.summary_md);
  return out;
}

}  // namespace kerb::cli
