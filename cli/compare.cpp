// kerb compare: every (algorithm, seed) pair trained as its own `kerb train` process (one thread
// each, as many at once as there are cores), then the learning curves over seeds, every final
// policy's evaluation on many episodes, the summaries, the figures and one video of the first
// algorithm's final policy.
#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "commands.hpp"
#include "comparison.hpp"
#include "interruption.hpp"
#include "progress_time.hpp"
#include "report.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/training/folder_lock.hpp"
#include "kerb/mpi/world.hpp"
#include "kerb/training/run.hpp"

extern char** environ;

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;

// Seed of the final evaluation's starts: kerb eval's default, so that its numbers are kerb eval's.
constexpr std::uint64_t kFinalEvalSeed = 1;

// A run is finished when its final checkpoint exists and progress.csv holds every epoch.
bool finished(const fs::path& dir, std::int64_t epochs) {
  if (!fs::exists(dir / "checkpoints" / "final.kerbckpt") || !fs::exists(dir / "progress.csv")) return false;
  std::ifstream in(dir / "progress.csv");
  std::int64_t lines = 0;
  for (std::string line; std::getline(in, line);) lines += !line.empty();
  return lines == epochs + 1;
}

std::string tail(const fs::path& file, int lines) {
  std::ifstream in(file);
  std::vector<std::string> all;
  for (std::string line; std::getline(in, line);) all.push_back(line);
  std::string out;
  for (std::size_t k = all.size() > static_cast<std::size_t>(lines) ? all.size() - lines : 0; k < all.size();
       ++k)
    out += "    " + all[k] + "\n";
  return out;
}

// Whether `kerb train --resume` can continue the unfinished run in `dir` (a checkpoint with a training
// state; otherwise it is trained again from the start).
bool resumable(const fs::path& dir) {
  try {
    resume_checkpoint(dir);
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

// Starts `kerb train` for one run with its output in RUN/train.log (appended to when the run is
// resumed from its last checkpoint); returns the child's pid.
pid_t spawn_train(const fs::path& self, const CompareOptions& o, const RunFolder& run, std::int64_t epochs,
                  bool resume) {
  fs::create_directories(run.dir);
  std::vector<std::string> args = {self.string(), "train", "--threads", "1"};
  if (resume) {
    args.insert(args.end(), {"--resume", run.dir.string()});
  } else {
    args.insert(args.end(), {"--algo", run.algorithm, "--seed", std::to_string(run.seed), "--epochs",
                             std::to_string(epochs), "--out", run.dir.string(), "--force"});
    if (!o.preset.config_path.empty()) args.insert(args.end(), {"--config", o.preset.config_path});
    if (!o.preset.task.empty()) args.insert(args.end(), {"--task", o.preset.task});
    for (const auto& s : o.preset.overrides) args.insert(args.end(), {"--set", s});
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  const std::string log = (run.dir / "train.log").string();
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | (resume ? O_APPEND : O_TRUNC), 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  // The run learns its parent's pid, so that it ends when this process ends (die_with_compare_parent).
  std::vector<std::string> env_text;
  // Under mpirun the run must not take itself for a rank of the world: the launcher's variables stay out.
  for (char** e = environ; *e; ++e)
    if (std::string_view(*e).rfind(std::string(kCompareParentVariable) + "=", 0) != 0 && !mpi::is_launcher_variable(*e))
      env_text.emplace_back(*e);
  env_text.push_back(fmt::format("{}={}", kCompareParentVariable, ::getpid()));
  std::vector<char*> envp;
  for (auto& e : env_text) envp.push_back(e.data());
  envp.push_back(nullptr);
  // A process group of its own: a signal reaches the run once, passed on by this process, and not a
  // second time from a terminal's Ctrl-C or mpirun's signal to this process's group (a second signal
  // of the same kind would end the run before it saves what it trained).
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&attributes, 0);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, self.c_str(), &actions, &attributes, argv.data(), envp.data());
  posix_spawnattr_destroy(&attributes);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0)
    throw std::runtime_error(fmt::format("cannot start '{}': {}", self.string(), std::strerror(rc)));
  return pid;
}

std::string run_label(const RunFolder& r) {
  return fmt::format("{} seed {}", r.algorithm, r.seed);
}

// The git commit of the build that trained a run (its run.toml), or "" when unreadable.
std::string trained_by(const fs::path& run) {
  try {
    return sim::Config::load((run / "run.toml").string()).get_string("git_commit", "");
  } catch (const std::exception&) {
    return "";
  }
}

// The figures plot_compare.py drew: figures/compare.png (every panel) first, then the others by name.
std::vector<std::string> figure_files(const fs::path& dir) {
  std::vector<std::string> names;
  if (fs::is_directory(dir / "figures"))
    for (const auto& e : fs::directory_iterator(dir / "figures"))
      if (e.path().extension() == ".png") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) {
    return std::make_pair(a != "compare.png", a) < std::make_pair(b != "compare.png", b);
  });
  for (auto& n : names) n = "figures/" + n;
  return names;
}


// mpirun -np N kerb compare: rank 0 plans the comparison, trains runs itself and hands the others out to
// the other ranks, one at a time as each asks; every run is a `kerb train` process as without MPI, writing
// its folder in the comparison's folder (on a file system every host shares). These are the messages'
// tags.
enum Tag : int {
  kReady = 1,  // rank -> 0: give me a run (empty)
  kRun = 2,    // 0 -> rank: train this run (encode_run)
  kStop = 3,   // 0 -> rank: no more runs (empty)
  kDone = 4,   // rank -> 0: the run ended: its wait status and seconds
  kEnd = 5,    // 0 -> rank: the comparison is written (empty); until then a stopped rank sleeps
};

// A run handed to another rank: its algorithm, seed, folder (absolute), epochs and whether it resumes.
std::string encode_run(const RunFolder& r, std::int64_t epochs, bool resume) {
  return fmt::format("{}\n{}\n{}\n{}\n{}", r.algorithm, r.seed, fs::absolute(r.dir).string(), epochs, resume ? 1 : 0);
}

struct HandedRun {
  RunFolder run;
  std::int64_t epochs = 0;
  bool resume = false;
};

HandedRun decode_run(const std::string& text) {
  std::vector<std::string> f;
  std::size_t begin = 0;
  for (std::size_t end; (end = text.find('\n', begin)) != std::string::npos; begin = end + 1)
    f.push_back(text.substr(begin, end - begin));
  f.push_back(text.substr(begin));
  if (f.size() != 5) throw std::runtime_error("kerb compare: a malformed run message from rank 0");
  return {{f[0], std::stoi(f[1]), fs::path(f[2])}, std::stoll(f[3]), f[4] == "1"};
}

// The loop of a rank other than 0: asks rank 0 for a run, trains it as `kerb train` (an interruption
// goes on to it), reports how it ended, until rank 0 says stop. An error here ends every rank (rank 0
// would otherwise wait for this one's report).
int serve_runs(const CompareOptions& o) {
  try {
    catch_interruptions();
    const fs::path self = fs::read_symlink("/proc/self/exe");
    for (;;) {
      mpi::send(0, kReady, "");
      const mpi::Message m = mpi::receive(0);
      if (m.tag == kStop) break;
      const HandedRun h = decode_run(m.text);
      const auto started = std::chrono::steady_clock::now();
      const pid_t child = spawn_train(self, o, h.run, h.epochs, h.resume);
      bool forwarded = false;
      int status = 0;
      for (;;) {
        if (interruption_flag().load() && !forwarded) {
          ::kill(child, interruption_signal());
          forwarded = true;
        }
        const pid_t pid = waitpid(child, &status, WNOHANG);
        if (pid == child) break;
        if (pid < 0 && errno != EINTR) throw std::runtime_error(fmt::format("waiting for a run: {}", std::strerror(errno)));
        ::usleep(50 * 1000);
      }
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      mpi::send(0, kDone, fmt::format("{} {}", status, seconds));
    }
    // Asleep while rank 0 aggregates (MPI's own waits spin, and would take a core from its final
    // evaluation).
    for (int from = 0, tag = 0; !mpi::probe(from, tag);) ::usleep(50 * 1000);
    if (mpi::receive(0).tag != kEnd) throw std::runtime_error("an unexpected message from rank 0");
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "kerb: error on MPI rank {}: {}\n", mpi::rank(), e.what());
    mpi::abort(2);
  }
}

// Rank 0's side of the other ranks' lifetime: the verdict on the comparison's plan, broadcast before
// they ask for runs (empty: the runs may start; sent by the destructor with an error when planning
// threw, which rank 0 reports itself), and once they serve runs, the end that they wait for.
class PlanVerdict {
 public:
  ~PlanVerdict() {
    if (!serving_) mpi::broadcast("the comparison was not planned");
  }
  /// The other ranks start asking for runs.
  void runs_may_start() {
    mpi::broadcast("");
    serving_ = true;
  }
  /// The comparison is written (or failed after the runs started): the other ranks end.
  void end_serving() {
    if (serving_)
      for (int r = 1; r < mpi::size(); ++r) mpi::send(r, kEnd, "");
  }

 private:
  bool serving_ = false;
};

// Rank 0's comparison (the whole comparison without MPI).
int compare_on_rank_0(const CompareOptions& o, PlanVerdict& verdict) {
  // The configuration is checked once, completely, before any run starts (each run checks it again).
  sim::Config config = load_preset(o.preset);
  if (o.epochs >= 0) config.set_override(fmt::format("train.epochs={}", o.epochs));
  check_schema(config);
  const std::unique_ptr<Task> task = load_task(config);
  const algorithms::TrainerConfig train = read_training_keys(config);
  const TaskColumns columns = task_columns(task->name(), train.risk_limit);
  config.check_all_used();
  for (const auto& a : o.algorithms) {
    try {
      algorithms::algorithm_info(a);
    } catch (const sim::ConfigError& e) {
      throw std::runtime_error(fmt::format("--algos: {}", e.what()));
    }
  }
  if (o.algorithms.empty()) throw std::runtime_error("--algos: give at least one algorithm");
  if (std::set<std::string>(o.algorithms.begin(), o.algorithms.end()).size() != o.algorithms.size())
    throw std::runtime_error("--algos: an algorithm is named twice");

  const fs::path dir(o.out);
  if (fs::exists(dir / "runs") && !o.force && !o.resume) {
    throw std::runtime_error(
        fmt::format("folder '{}' already holds a comparison (runs/); pass --resume to finish it (finished "
                    "runs are kept) or "
                    "--force to train every run again",
                    dir.string()));
  }
  // What the runs are trained with. A resumed comparison must be the same one: finished runs of
  // other settings would otherwise be mixed in silently.
  std::string settings = fmt::format(
      "# kerb compare's settings for every run (the resolved preset; seeds 1..{} and these algorithms).\n"
      "# --resume refuses a folder whose settings differ.\nalgorithms = [",
      o.seeds);
  for (std::size_t k = 0; k < o.algorithms.size(); ++k)
    settings += fmt::format("{}\"{}\"", k ? ", " : "", o.algorithms[k]);
  settings += fmt::format("]\nseeds = {}\n\n{}", o.seeds, config.to_toml());
  const fs::path settings_file = dir / "compare.toml";
  if (o.resume && fs::exists(settings_file)) {
    std::ifstream in(settings_file);
    const std::string before((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (before != settings)
      throw std::runtime_error(fmt::format(
          "folder '{}' holds a comparison started with other settings ('{}' differs from this "
          "command's); run the same command with --resume, choose another --out, or pass --force to "
          "train every run again",
          dir.string(), settings_file.string()));
  }
  // One process per comparison folder (a --resume while it runs would train the same runs twice).
  const training::FolderLock lock(dir, fmt::format("kerb compare --out {}", dir.string()));
  fs::create_directories(dir / "runs");
  write_file(settings_file, settings);

  std::vector<RunFolder> planned;
  for (const auto& a : o.algorithms)
    for (int s = 1; s <= o.seeds; ++s)
      planned.push_back({a, s, dir / "runs" / fmt::format("{}_seed{}", a, s)});
  std::vector<RunFolder> todo;
  for (const auto& r : planned)
    if (o.force || !finished(r.dir, train.epochs)) todo.push_back(r);
  // An unfinished run of a resumed comparison goes on from its last checkpoint (its settings are the
  // comparison's, checked above); one without a resumable checkpoint starts over.
  std::set<fs::path> resume;
  if (o.resume)
    for (const auto& r : todo)
      if (resumable(r.dir)) resume.insert(r.dir);
  std::stable_sort(todo.begin(), todo.end(), [](const RunFolder& a, const RunFolder& b) {
    // The costliest runs first, so that the last ones to finish are short.
    return algorithms::algorithm_info(a.algorithm).relative_cost > algorithms::algorithm_info(b.algorithm).relative_cost;
  });

  // Runs at once on this rank; under mpirun one per rank unless --jobs says otherwise (every rank reads the
  // same --jobs), so the launcher's slots are the runs at once.
  const int ranks = mpi::size();
  const int jobs = o.jobs > 0 ? o.jobs : ranks > 1 ? 1 : agents::ThreadPool::hardware_threads();
  const int all_jobs = jobs * ranks;
  std::string algos;
  for (const auto& a : o.algorithms) algos += (algos.empty() ? "" : ",") + a;
  fmt::print(
      "kerb compare: {} | {} | {} seeds | {} epochs | {} runs to train ({} finished), {} at once{} | {}\n",
      task->name(), algos, o.seeds, train.epochs, todo.size(), planned.size() - todo.size(), all_jobs,
      ranks > 1 ? fmt::format(" on {} MPI ranks", ranks) : "", dir.string());
  if (!resume.empty())
    fmt::print("kerb compare: {} of them resumed from their last checkpoints (kerb train --resume)\n", resume.size());
  std::fflush(stdout);

  const auto start = std::chrono::steady_clock::now();
  const fs::path self = fs::read_symlink("/proc/self/exe");
  using Clock = std::chrono::steady_clock;
  std::map<pid_t, std::pair<RunFolder, Clock::time_point>> running;  // this rank's runs, by child pid
  std::map<int, std::pair<RunFolder, Clock::time_point>> remote;     // the other ranks' runs, by rank
  int stopped = 0;                                                   // ranks told that no run is left
  std::size_t next = 0, done = 0;
  std::vector<double> durations;  // of the runs that finished, for the estimate of the time left
  std::string failure;
  // A run ended, here or on another rank, with wait status `status` after `seconds`.
  auto finish = [&](const RunFolder& run, int status, double seconds) {
    ++done;
    const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (!ok && interruption_flag().load()) {
      fmt::print("  [{}/{}] {} interrupted\n", done, todo.size(), run_label(run));
    } else if (!ok) {
      const std::string how = WIFEXITED(status) ? fmt::format("exit code {}", WEXITSTATUS(status))
                                                : fmt::format("signal {}", WTERMSIG(status));
      if (failure.empty())
        failure =
            fmt::format("run {} ({}) failed with {}; the end of {}:\n{}", run_label(run), run.dir.string(),
                        how, (run.dir / "train.log").string(), tail(run.dir / "train.log", 6));
      fmt::print("  [{}/{}] {} failed ({})\n", done, todo.size(), run_label(run), how);
    } else {
      const RunProgress p = read_progress(run.dir / "progress.csv", run.algorithm, run.seed);
      durations.push_back(seconds);
      const auto now = Clock::now();
      std::vector<double> running_for;
      for (const auto& [child, what] : running) running_for.push_back(std::chrono::duration<double>(now - what.second).count());
      for (const auto& [rank, what] : remote) running_for.push_back(std::chrono::duration<double>(now - what.second).count());
      const auto left = runs_time_left(durations, running_for, todo.size() - next, all_jobs);
      fmt::print("  [{}/{}] {:<14} {:6.1f} s | {} | {}\n", done, todo.size(), run_label(run), seconds,
                 finished_run_summary(p, columns.violation_name),
                 compare_progress(done, todo.size(), std::chrono::duration<double>(now - start).count(), left));
    }
    std::fflush(stdout);
  };
  // Ctrl-C, SIGTERM or SIGHUP: no new run starts, the signal goes on to the runs (each stops at its
  // next iteration and keeps what it trained), and this process waits for them.
  catch_interruptions();
  bool forwarded = false;
  verdict.runs_may_start();
  try {
    // Whether more runs start: none after an interruption or a failure.
    auto runs_left = [&] { return !interruption_flag().load() && failure.empty() && next < todo.size(); };
    while (runs_left() || !running.empty() || !remote.empty() || stopped < ranks - 1) {
      const bool interrupted = interruption_flag().load();
      while (runs_left() && static_cast<int>(running.size()) < jobs) {
        const RunFolder& r = todo[next++];
        running[spawn_train(self, o, r, train.epochs, resume.contains(r.dir))] = {r, Clock::now()};
      }
      if (interrupted && !forwarded) {
        for (const auto& [child, what] : running) ::kill(child, interruption_signal());
        forwarded = true;
      }
      bool waited = false;  // whether anything happened in this pass (else a short sleep)
      // The other ranks (each runs one at a time; their launcher forwards the signals to them).
      for (int from = 0, tag = 0; mpi::probe(from, tag);) {
        const mpi::Message m = mpi::receive(from);
        waited = true;
        if (m.tag == kReady) {
          if (runs_left()) {
            const RunFolder& r = todo[next++];
            mpi::send(from, kRun, encode_run(r, train.epochs, resume.contains(r.dir)));
            remote[from] = {r, Clock::now()};
          } else {
            mpi::send(from, kStop, "");
            ++stopped;
          }
        } else if (m.tag == kDone) {
          const auto it = remote.find(from);
          if (it == remote.end()) throw std::runtime_error(fmt::format("MPI rank {} reported a run it was not given", from));
          int status = 0;
          double seconds = 0.0;
          if (std::sscanf(m.text.c_str(), "%d %lf", &status, &seconds) != 2)
            throw std::runtime_error(fmt::format("a malformed report from MPI rank {}: '{}'", from, m.text));
          const RunFolder run = it->second.first;
          remote.erase(it);
          finish(run, status, seconds);
        } else {
          throw std::runtime_error(fmt::format("an unexpected message (tag {}) from MPI rank {}", m.tag, from));
        }
      }
      int status = 0;
      // Polled, so that a signal that arrives between the check above and the wait is seen.
      const pid_t pid = running.empty() ? 0 : waitpid(-1, &status, WNOHANG);
      if (pid < 0 && errno != EINTR) throw std::runtime_error(fmt::format("waiting for the runs: {}", std::strerror(errno)));
      if (pid > 0) {
        waited = true;
        if (const auto it = running.find(pid); it != running.end()) {
          const auto [run, started] = it->second;
          running.erase(it);
          finish(run, status, std::chrono::duration<double>(Clock::now() - started).count());
        }
      }
      if (!waited) ::usleep(50 * 1000);
    }
  } catch (const std::exception& e) {
    // The other ranks would wait for rank 0 for ever.
    if (ranks > 1) {
      fmt::print(stderr, "kerb: error: {}\n", e.what());
      mpi::abort(2);
    }
    throw;
  }
  if (interruption_flag().load()) {
    const int signal = interruption_signal();
    fmt::print(
        "kerb compare: interrupted by {}; the finished runs are kept, the interrupted ones hold what they "
        "trained (their INCOMPLETE file says how far they got). The same command with --resume continues the "
        "unfinished runs from their last checkpoints.\n",
        signal_name(signal));
    std::fflush(stdout);
    return 128 + signal;
  }
  if (!failure.empty())
    throw std::runtime_error(failure + "  (the finished runs are kept; --resume goes on)");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  // Aggregation over every planned run (trained now or before), the final evaluation included.
  const ConvergenceRule rule;
  ComparisonInfo info;
  info.task = columns;
  info.algorithms = o.algorithms;
  for (int s = 1; s <= o.seeds; ++s) info.seeds.push_back(s);
  info.epochs = train.epochs;
  info.wall_seconds = todo.size() == planned.size() ? wall : std::nan("");
  info.jobs = all_jobs;
  info.mpi_ranks = ranks;
  info.command = fmt::format("kerb compare {}--algos {} --seeds {} --epochs {} --out {}",
                             // The preset as given (two presets may share a task, as intersection and
                             // intersection_paper do); without either, the default preset's task.
                             !o.preset.config_path.empty() ? fmt::format("--config {} ", o.preset.config_path)
                             : !o.preset.task.empty()      ? fmt::format("--task {} ", o.preset.task)
                                                           : fmt::format("--task {} ", task->name()),
                             algos, o.seeds, train.epochs, o.out);
  for (const auto& s : o.preset.overrides) info.command += " --set " + s;
  info.command += fmt::format(" --final-eval-episodes {}", o.final_eval_episodes);
  info.eval_episodes = train.eval_episodes;
  info.final_eval_episodes = o.final_eval_episodes;
  info.final_eval_seed = kFinalEvalSeed;
  // The final evaluation on this rank's cores (the other ranks are done).
  const Aggregation result = aggregate_comparison(dir, planned, info, rule,
                                                  ranks > 1 ? agents::ThreadPool::hardware_threads() : jobs);
  if (info.final_eval_episodes > 0)
    fmt::print(
        "kerb compare: final evaluation of {} final policies x {} episodes (starts from seed {}) "
        "in {:.1f} s; wrote {}\n",
        planned.size(), info.final_eval_episodes, info.final_eval_seed, result.final_eval_seconds,
        (dir / "final_eval.csv").string());
  fmt::print("\n{}\n", result.summary_md);
  fmt::print("kerb compare: {} runs in {:.1f} s wall time; wrote {}/curves.csv, summary.md, summary.json\n",
             todo.size(), wall, dir.string());

  int code = 0;
  const RunFolder& first = planned.front();  // the run whose final policy the video shows
  const std::string video_name = fmt::format("{}_seed{}", first.algorithm, first.seed);  // .mp4 and .png
  if (o.plots) {
    const std::string command = shell_quote(python()) + " " +
                                shell_quote(scripts_dir() + "/plot_compare.py") + " " +
                                shell_quote(dir.string());
    if (std::system(command.c_str()) != 0) {
      fmt::print(stderr,
                 "kerb compare: the figures were not drawn ('{}' failed); the tables are written. Install "
                 "python3-matplotlib (./install-deps.sh), set KERB_PYTHON, or pass --no-plots.\n",
                 command);
      code = 1;
    }
  }
  if (o.video) {
    RenderOptions render;
    render.checkpoint = (first.dir / "checkpoints" / "final.kerbckpt").string();
    render.out = (dir / (video_name + ".mp4")).string();
    render.still = (dir / (video_name + ".png")).string();
    run_render(render);
  }
  ReportContent report;
  report.table = result.table;
  for (const char* f : {"summary.md", "summary.json", "curves.csv", "final_eval.csv", "compare.toml"})
    if (fs::exists(dir / f)) report.files.emplace_back(f);
  if (!o.plots)
    report.figures_left_out = "not drawn (--no-plots)";
  else if (code != 0)
    report.figures_left_out = "not drawn, scripts/plot_compare.py failed when kerb compare ran";
  else
    report.figures = figure_files(dir);
  report.video_title = run_label(first);
  if (o.video) {
    // H.264 in MP4, or Motion JPEG in AVI when neither H.264 nor MPEG-4 could be written.
    report.video = fs::exists(dir / (video_name + ".mp4")) ? video_name + ".mp4" : video_name + ".avi";
    report.video_poster = video_name + ".png";
  } else {
    report.video_left_out = "not rendered (--no-video)";
  }
  for (const auto& r : planned)
    report.runs.push_back({run_label(r), "runs/" + r.dir.filename().string(), trained_by(r.dir)});
  report.settings = settings;
  report.kerb_version = training::build_info().kerb_version;
  report.git_commit = training::build_info().git_commit;
  write_file(dir / "report.html", report_html(report));
  fmt::print("kerb compare: figures in {}/figures/, summary in {}/summary.md, report in {}/report.html\n",
             dir.string(), dir.string(), dir.string());
  return code;
}

}  // namespace

int run_compare(const CompareOptions& o) {
  // A rank here starts runs and evaluates on its threads: mpirun's binding to one core would put
  // them all on that core.
  if (mpi::launched_by_mpi()) mpi::release_binding();
  if (mpi::rank() != 0) return mpi::broadcast("").empty() ? serve_runs(o) : 2;
  PlanVerdict verdict;
  if (mpi::size() == 1) return compare_on_rank_0(o, verdict);
  try {
    const int code = compare_on_rank_0(o, verdict);
    verdict.end_serving();
    return code;
  } catch (const std::exception& e) {
    // The other ranks learnt of it (the plan's verdict, or every one told to stop) and end.
    verdict.end_serving();
    throw training::RankError(e.what(), false);
  }
}

}  // namespace kerb::cli
