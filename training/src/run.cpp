// A training run and its folder (see run.hpp).
#include "kerb/training/run.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <memory>
#include <new>
#include <stdexcept>

#include "kerb/agents/checkpoint.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/training/folder_lock.hpp"

namespace kerb::training {
namespace {

namespace fs = std::filesystem;

// Removes what a run writes into a run folder's checkpoints/ and videos/ (epoch and final
// checkpoints, their partial writes NAME.kerbckpt.tmp.PID, epoch videos); other files stay.
void remove_run_outputs(const fs::path& dir) {
  for (const char* sub : {"checkpoints", "videos"}) {
    std::error_code error;
    if (!fs::is_directory(dir / sub, error)) continue;
    for (const fs::directory_entry& entry : fs::directory_iterator(dir / sub)) {
      const std::string name = entry.path().filename().string();
      const bool ours = name.ends_with(".kerbckpt") || name.find(".kerbckpt.tmp.") != std::string::npos ||
                        (name.starts_with("epoch_") && name.ends_with(".mp4"));
      if (ours && entry.is_regular_file()) fs::remove(entry.path());
    }
  }
}

// Removes partial checkpoint writes (NAME.kerbckpt.tmp.PID) a killed process left in DIR/checkpoints.
void remove_partial_checkpoints(const fs::path& dir) {
  std::error_code error;
  if (!fs::is_directory(dir / "checkpoints", error)) return;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir / "checkpoints")) {
    if (entry.path().filename().string().find(".kerbckpt.tmp.") != std::string::npos && entry.is_regular_file())
      fs::remove(entry.path());
  }
}

// The policy updates a checkpoint's training state has done (-1: it has none, so it cannot be resumed).
std::int64_t iterations_of(const agents::Checkpoint& c) {
  if (c.training_state.empty()) return -1;
  try {
    return agents::StateReader(c.training_state).integers("counters", 4)[2];
  } catch (const std::invalid_argument&) {
    return -1;  // Trainer::resume() names what is wrong
  }
}

// Cuts `file` after its first `lines` lines (the rows a resumed run keeps, then appends to). Throws
// naming the file when it holds fewer.
void keep_lines(const fs::path& file, std::int64_t lines, const std::string& what) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("cannot read '{}'", file.string()));
  std::uintmax_t offset = 0;
  std::int64_t seen = 0;
  for (char c; seen < lines && in.get(c);) {
    ++offset;
    if (c == '\n') ++seen;
  }
  if (seen < lines)
    throw std::runtime_error(fmt::format("'{}' holds {} complete lines, the checkpoint needs {} ({}): the run folder "
                                         "does not fit its checkpoints",
                                         file.string(), seen, lines, what));
  in.close();
  fs::resize_file(file, offset);
}

// run.toml: what the run is and the build that made it.
std::string run_toml(int threads, int ranks, const std::string& algo, const std::string& task, std::uint64_t seed,
                     const std::string& init_policy) {
  const std::time_t now = std::time(nullptr);
  char started[32];
  std::strftime(started, sizeof started, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  const BuildInfo& b = build_info();
  return fmt::format(
      "kerb_version = \"{}\"\ngit_commit = \"{}\"\ncompiler = \"{}\"\nbuild_type = \"{}\"\n"
      "cxx_flags = \"{}\"\nthreads = {}\nalgorithm = \"{}\"\ntask = \"{}\"\nseed = {}\n"
      "started = \"{}\"\ninit_policy = \"{}\"\n",
      b.kerb_version, b.git_commit, b.compiler, b.build_type, b.cxx_flags, threads, algo, task, seed, started,
      init_policy) +
         // Trained over MPI ranks (threads is then per rank); left out of a run of one process.
         (ranks > 1 ? fmt::format("mpi_ranks = {}\n", ranks) : std::string());
}

}  // namespace

int checkpoint_epoch(const std::string& name) {
  const std::string prefix = "epoch_", suffix = ".kerbckpt";
  if (name.size() <= prefix.size() + suffix.size() || !name.starts_with(prefix) || !name.ends_with(suffix)) return -1;
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stoi(digits);
}

std::filesystem::path resume_checkpoint(const std::filesystem::path& dir) {
  if (!fs::exists(dir / "config.toml") || !fs::exists(dir / "run.toml"))
    throw std::runtime_error(fmt::format("'{}' holds no run (no config.toml and run.toml): nothing to resume",
                                         dir.string()));
  if (fs::exists(dir / "checkpoints" / "final.kerbckpt"))
    throw std::runtime_error(fmt::format(
        "the run in '{}' already finished (checkpoints/final.kerbckpt): nothing to resume; train again with "
        "--out {} --force to start it over",
        dir.string(), dir.string()));
  // The latest of the highest-numbered epoch checkpoint and the interruption's.
  std::vector<fs::path> candidates;
  std::error_code error;
  if (fs::is_directory(dir / "checkpoints", error)) {
    fs::path highest;
    int highest_epoch = -1;
    for (const fs::directory_entry& entry : fs::directory_iterator(dir / "checkpoints")) {
      const std::string name = entry.path().filename().string();
      if (name == "interrupted.kerbckpt") candidates.push_back(entry.path());
      const int epoch = checkpoint_epoch(name);
      if (epoch > highest_epoch) {
        highest_epoch = epoch;
        highest = entry.path();
      }
    }
    if (highest_epoch >= 0) candidates.push_back(highest);
  }
  if (candidates.empty())
    throw std::runtime_error(fmt::format(
        "the run in '{}' has no checkpoint to resume from (checkpoints/epoch_NNNN.kerbckpt, written every "
        "train.checkpoint_every epochs, or checkpoints/interrupted.kerbckpt); train again with --out {} --force",
        dir.string(), dir.string()));
  fs::path best;
  std::int64_t best_iterations = -1;
  std::string refused;
  for (const fs::path& candidate : candidates) {
    const agents::Checkpoint c = agents::load_checkpoint(candidate);  // its errors name the file
    const std::int64_t iterations = iterations_of(c);
    if (iterations < 0 && refused.empty())
      refused = fmt::format("checkpoint '{}' has format version {} and no training state: it cannot be resumed",
                            candidate.string(), c.format_version);
    if (iterations > best_iterations) {
      best_iterations = iterations;
      best = candidate;
    }
  }
  if (best_iterations < 0) throw std::runtime_error(refused + fmt::format("; train again with --out {} --force", dir.string()));
  return best;
}

std::string format_number(double v) {
  return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string("nan");
}

void write_file(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(fmt::format("cannot write '{}'", tmp.string()));
    out << text;
    if (!out.flush()) throw std::runtime_error(fmt::format("cannot write '{}'", tmp.string()));
  }
  fs::rename(tmp, path);
}

std::string not_a_seed(const std::string& text) {
  return fmt::format("'{}' is not a seed: give an integer from 0 to {}", text, kMaxSeed);
}

std::string not_in_range(const std::string& text, std::int64_t min, std::int64_t max) {
  return fmt::format("Value {} not in range {} to {}", text, min, max);
}

void check_run_options(const RunOptions& o) {
  if (o.threads < 0 || o.threads > kMaxThreads)
    throw sim::ConfigError("--threads: " + not_in_range(std::to_string(o.threads), 1, kMaxThreads));
  if (!o.resume.empty()) return;  // the run's own algorithm, seed and epochs
  const std::vector<std::string>& names = algorithms::algorithm_names();
  if (std::find(names.begin(), names.end(), o.algo) == names.end())
    throw sim::ConfigError(fmt::format("--algo: {} not in {{{}}}", o.algo, fmt::join(names, ",")));
  if (o.seed < -1) throw sim::ConfigError("--seed: " + not_a_seed(std::to_string(o.seed)));
  if (o.epochs != -1 && (o.epochs < 1 || o.epochs > kMaxEpochs))
    throw sim::ConfigError("--epochs: " + not_in_range(std::to_string(o.epochs), 1, kMaxEpochs));
}

RunResult train_run(const RunOptions& o, const RunHooks& hooks) {
  // Over several ranks every rank trains the same run; rank 0 alone writes the folder and talks.
  const agents::Collective* ranks = o.collective;
  const bool writer = !ranks || ranks->rank() == 0;
  auto say = [&hooks, writer](const std::string& line) {
    if (writer && hooks.say) hooks.say(line);
  };
  // Over several ranks the setup ends at two meetings (before rank 0 writes anything, and before the
  // training): a rank that fails on the way meets the others with its error, and every rank throws it.
  auto meet = [ranks](const std::string& error) {
    if (!ranks) return;
    const std::vector<std::string> errors = ranks->all_gather(error);
    for (std::size_t r = 0; r < errors.size(); ++r)
      if (!errors[r].empty())
        throw RankError(r == 0 ? errors[r] : fmt::format("MPI rank {}: {}", r, errors[r]), ranks->rank() != 0);
  };
  check_run_options(o);
  const bool resuming = !o.resume.empty();
  if (resuming == !o.out.empty())
    throw std::runtime_error("give --out DIR to start a run or --resume DIR to continue one (not both)");
  if (o.video_every > 0 && !hooks.render_video)
    throw std::invalid_argument("train_run: video_every > 0 needs a render_video hook");
  const fs::path dir(resuming ? o.resume : o.out);
  // A resumed run is the run's own: its config.toml, and the algorithm of its run.toml.
  std::optional<FolderLock> resume_lock, lock;
  fs::path start_checkpoint;
  std::string algo = o.algo;
  sim::Config config;
  std::unique_ptr<tasks::Task> task_runtime;
  algorithms::TrainerConfig train;
  int checkpoint_every = 0, threads = 0;
  std::optional<algorithms::Trainer> trainer_storage;
  std::ofstream progress, iterations;
  RunResult result;
  try {
    if (resuming) {
      if (!fs::exists(dir / "config.toml") || !fs::exists(dir / "run.toml"))  // before the lock creates DIR
        throw std::runtime_error(fmt::format("'{}' holds no run (no config.toml and run.toml): nothing to resume",
                                             dir.string()));
      // Held from here on, so that a process still writing the run is refused before anything is read.
      if (writer) resume_lock.emplace(dir, fmt::format("kerb train --resume {}", dir.string()));
      start_checkpoint = resume_checkpoint(dir);
      config = sim::Config::load((dir / "config.toml").string());
      sim::Config run_info = sim::Config::load((dir / "run.toml").string());
      algo = run_info.get_string("algorithm", "");
    } else {
      config = load_preset(o.preset);
      if (o.seed >= 0) config.set_override(fmt::format("train.seed={}", o.seed));
      if (o.epochs >= 0) config.set_override(fmt::format("train.epochs={}", o.epochs));
    }
    tasks::check_schema(config);
    task_runtime = tasks::load_task(config);  // its env and controller keys
    const std::string& task = task_runtime->name();
    train = algorithms::load_trainer_config(config);
    // The policy's size, for the algorithm's optimizer state, from one probe environment.
    const auto probe = task_runtime->make_env(0, 1);
    const agents::GaussianPolicy sizes(static_cast<Eigen::Index>(probe->spec().observation_dim()),
                                       probe->spec().action_low, probe->spec().action_high, train.policy);
    std::unique_ptr<algorithms::Algorithm> algorithm = algorithms::make_algorithm(
        algo, config, sizes.param_count(), algorithms::constraints_of(train, probe->spec().risk_names));
    algorithms::CheckpointSettings checkpoints;
    algorithms::checkpoint_keys().read(config, checkpoints);
    checkpoint_every = checkpoints.every;
    config.check_all_used();
    if (!resuming && hooks.note && writer) {
      if (const std::string note = defaults_note(config, task); !note.empty()) hooks.note("kerb train: " + note);
    }

    // The run folder: never overwrite a finished or running run unless asked to.
    if (!resuming && fs::exists(dir / "progress.csv") && !o.force) {
      throw RunFolderError(
          fmt::format("run folder '{}' already holds a run (progress.csv); choose another --out "
                      "or pass --force to overwrite it",
                      dir.string()));
    }

    auto make_env = [&](std::size_t i, std::size_t n) { return task_runtime->make_env(i, n); };
    threads = o.threads > 0 ? o.threads : agents::ThreadPool::hardware_threads();
    // The trainer allocates every buffer of the run up front: a configuration too big for memory fails
    // here, before the run folder exists, and the error names the keys that size the buffers.
    try {
      trainer_storage.emplace(train, make_env, std::move(algorithm), threads);
    } catch (const std::bad_alloc&) {
      throw std::runtime_error(fmt::format(
          "not enough memory for the run's buffers: train.learners = {} x train.steps_per_iteration = {} "
          "samples per iteration, networks of {} policy parameters (policy.hidden, critic.hidden); lower them",
          train.learners, train.steps_per_iteration, sizes.param_count()));
    }
    algorithms::Trainer& trainer = *trainer_storage;
    trainer.set_collective(ranks);
    if (!o.init_policy.empty()) {
      const agents::Checkpoint start = agents::load_checkpoint(o.init_policy);
      if (start.normalizer || train.normalize_observations)
        throw std::runtime_error(fmt::format(
            "--init-policy '{}': starting from a policy needs train.normalize_observations = false and a "
            "checkpoint without a normalizer",
            o.init_policy));
      try {
        trainer.set_initial_policy(start.policy);
      } catch (const std::invalid_argument& e) {
        throw std::runtime_error(fmt::format("--init-policy '{}': {}", o.init_policy, e.what()));
      }
    }
    // One process per run folder: a second run (or a comparison resumed while this one runs) is refused
    // instead of writing the same files.
    if (!resuming && writer) lock.emplace(dir, fmt::format("kerb train --out {}", dir.string()));
    if (resuming) {
      // The run goes on from its latest checkpoint; the logs keep what came before it.
      const agents::Checkpoint start = agents::load_checkpoint(start_checkpoint);
      try {
        trainer.resume(start);
      } catch (const std::invalid_argument& e) {
        throw std::runtime_error(fmt::format("checkpoint '{}': cannot resume the run in '{}' from it: {}",
                                             start_checkpoint.string(), dir.string(), e.what()));
      }
    }
    meet("");  // every rank has read what it reads (the checkpoint, --init-policy): rank 0 may write
    if (writer && resuming) {
      remove_partial_checkpoints(dir);
      keep_lines(dir / "progress.csv", 1 + trainer.epochs_done(),
                 fmt::format("a header and {} epochs", trainer.epochs_done()));
      keep_lines(dir / "iterations.csv", trainer.iterations_done() > 0 ? 1 + trainer.iterations_done() : 0,
                 fmt::format("a header and {} iterations", trainer.iterations_done()));
      if (o.video_every > 0) fs::create_directories(dir / "videos");
    } else if (writer) {
      // After --init-policy is read (it may be one of them): an overwritten run's checkpoints, partial
      // checkpoint writes and videos go, so that none of them is mistaken for the new run's.
      if (o.force) remove_run_outputs(dir);
      fs::remove(dir / "INCOMPLETE");  // an overwritten run's marker
      fs::create_directories(dir / "checkpoints");
      if (o.video_every > 0) fs::create_directories(dir / "videos");

      write_file(dir / "config.toml",
                 fmt::format("# The fully resolved configuration of this run (defaults included).\n{}",
                             config.to_toml()));
      write_file(dir / "run.toml", run_toml(threads, ranks ? ranks->size() : 1, algo, task, train.seed, o.init_policy));
    }

    result.dir = dir;
    result.epochs = train.epochs;
    result.columns = algorithms::progress_columns(trainer.metric_names(), trainer.risk_names());
    if (writer) {
      progress.open(dir / "progress.csv", resuming ? std::ios::app : std::ios::trunc);
      if (!progress) throw std::runtime_error(fmt::format("cannot write '{}'", (dir / "progress.csv").string()));
      if (!resuming) {  // a resumed run appends to the header and rows it keeps
        for (std::size_t k = 0; k < result.columns.size(); ++k) progress << (k ? "," : "") << result.columns[k].name;
        progress << "\n";
      }
      // One row per iteration with the algorithm's diagnostics (CPO's case, multipliers, line search...).
      iterations.open(dir / "iterations.csv", resuming ? std::ios::app : std::ios::trunc);
      if (!iterations)
        throw std::runtime_error(fmt::format("cannot write '{}'", (dir / "iterations.csv").string()));
    }
    meet("");  // rank 0 has its folder: the ranks train
  } catch (const RankError&) {
    throw;
  } catch (const std::exception& e) {
    meet(e.what()[0] ? e.what() : "the run could not be set up");
    throw;
  }
  algorithms::Trainer& trainer = *trainer_storage;
  const std::string& task = task_runtime->name();
  const std::vector<algorithms::ProgressColumn>& columns = result.columns;
  say(fmt::format(
      "kerb train: {} on {} | {} learners x {} steps, {} iterations per epoch, {} epochs | seed {} | {} "
      "threads{} | {}",
      algo, task, train.learners, train.steps_per_iteration, train.iterations_per_epoch, train.epochs,
      train.seed, threads, ranks && ranks->size() > 1 ? fmt::format(" x {} MPI ranks", ranks->size()) : "",
      dir.string()));
  if (resuming)
    say(fmt::format("kerb train: resuming from {} after {} epochs and {} policy updates", start_checkpoint.string(),
                    trainer.epochs_done(), trainer.iterations_done()));
  std::vector<algorithms::IterationColumn> iteration_columns;  // from this process's first update
  trainer.on_iteration([&](std::int64_t iteration, const algorithms::UpdateDiagnostics& d) {
    if (hooks.poll) hooks.poll();
    if (!writer) return;
    if (iteration_columns.empty()) iteration_columns = algorithms::iteration_columns(d);
    if (iteration == 1) {  // a resumed run appends to the header it keeps
      for (const algorithms::IterationColumn& c : iteration_columns) iterations << c.name << ",";
      iterations << algorithms::iteration_note_column << "\n";
    }
    for (const algorithms::IterationColumn& c : iteration_columns) {
      const double v = c.value(iteration, d);
      iterations << (c.integer ? fmt::format("{}", static_cast<std::int64_t>(v)) : format_number(v)) << ",";
    }
    std::string note = d.note;  // CSV-quoted
    for (std::size_t k = 0; (k = note.find('"', k)) != std::string::npos; k += 2) note.insert(k, 1, '"');
    iterations << "\"" << note << "\"\n";
  });
  // The caller's stop request (the CLI's signal flag) stops the run at the next iteration boundary.
  trainer.set_stop_flag(hooks.stop_flag);
  if (hooks.poll) hooks.poll();
  // The epochs' elapsed time counts this call's epochs (a resumed run's too).
  const auto run_start = std::chrono::steady_clock::now();
  const int epochs_before = trainer.epochs_done();
  trainer.run([&](const algorithms::EpochStats& s, const algorithms::Trainer& t) {
    result.last_epoch = s;
    if (!writer) {  // the other ranks take part in the checkpoint (it gathers the learners' states)
      if (checkpoint_every > 0 && s.epoch % checkpoint_every == 0) t.checkpoint();
      return;
    }
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const double v = columns[k].value(s);
      progress << (k ? "," : "") << (columns[k].integer ? fmt::format("{}", static_cast<std::int64_t>(v)) : format_number(v));
    }
    progress << "\n";
    progress.flush();
    iterations.flush();
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
    if (hooks.on_epoch) hooks.on_epoch(EpochReport{s, columns, t, elapsed, epochs_before});
    if (o.video_every > 0 && (s.epoch % o.video_every == 0 || s.epoch == train.epochs)) {
      // The same starts every time (the run's seed), so that videos of different epochs compare.
      const fs::path video = dir / "videos" / fmt::format("epoch_{:04d}.mp4", s.epoch);
      hooks.render_video(VideoRequest{*task_runtime, t, algo, s.epoch, video});
    }
    if (checkpoint_every > 0 && s.epoch % checkpoint_every == 0) {
      agents::save_checkpoint(dir / "checkpoints" / fmt::format("epoch_{:04d}.kerbckpt", s.epoch),
                              t.checkpoint());
    }
  });
  result.epochs_done = trainer.epochs_done();
  result.iterations_done = trainer.iterations_done();
  if (trainer.stopped()) {
    // What was trained is kept, under a name that does not claim the run finished.
    progress.flush();
    iterations.flush();
    result.stopped = true;
    result.cause = hooks.stop_cause ? hooks.stop_cause() : std::string("a stop request");
    result.checkpoint = dir / "checkpoints" / "interrupted.kerbckpt";
    const agents::Checkpoint stopped = trainer.checkpoint();  // on every rank
    if (writer) agents::save_checkpoint(result.checkpoint, stopped);
    if (writer)
      write_file(dir / "INCOMPLETE",
               fmt::format("interrupted by {} after {} of {} epochs ({} policy updates); progress.csv holds "
                           "the finished epochs, checkpoints/interrupted.kerbckpt the run after the last "
                           "update. Continue it with: kerb train --resume {}\n",
                           result.cause, trainer.epochs_done(), train.epochs, trainer.iterations_done(),
                           dir.string()));
    result.message = fmt::format(
        "kerb train: interrupted by {} after {} of {} epochs ({} policy updates); the run so far is in "
        "{}, progress.csv holds the finished epochs, and {} marks the run as incomplete. Continue it with "
        "kerb train --resume {} (or train again with --force to start it over).",
        result.cause, trainer.epochs_done(), train.epochs, trainer.iterations_done(), result.checkpoint.string(),
        (dir / "INCOMPLETE").string(), dir.string());
    say(result.message);
    return result;
  }
  result.checkpoint = dir / "checkpoints" / "final.kerbckpt";
  const agents::Checkpoint final_checkpoint = trainer.checkpoint(true);  // on every rank
  if (!writer) return result;
  agents::save_checkpoint(result.checkpoint, final_checkpoint);
  // The run is complete: an interruption's marker and checkpoint (of a resumed run) no longer apply.
  fs::remove(dir / "checkpoints" / "interrupted.kerbckpt");
  fs::remove(dir / "INCOMPLETE");
  result.message = fmt::format("kerb train: done; progress {}, checkpoint {}", (dir / "progress.csv").string(),
                               result.checkpoint.string());
  say(result.message);
  return result;
}

}  // namespace kerb::training
