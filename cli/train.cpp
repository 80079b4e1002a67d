// kerb train and kerb eval --checkpoint.
#include <fmt/format.h>
#include <fmt/os.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <new>
#include <optional>
#include <stdexcept>

#include "commands.hpp"
#include "folder_lock.hpp"
#include "interruption.hpp"
#include "git_commit.hpp"  // KERB_GIT_COMMIT, generated at build time
#include "progress_time.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/agents/thread_pool.hpp"
#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/render/task_video.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "keys.hpp"
#include "tasks.hpp"

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;

/// The preset schema this build reads.

// Removes what kerb train writes into a run folder's checkpoints/ and videos/ (epoch and final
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

sim::Config load_config_for(const PresetOptions& preset, const std::string& checkpoint) {
  std::string default_config;
  if (!checkpoint.empty()) {
    // Absolute first: a bare "final.kerbckpt" given inside the checkpoints folder has no parent path.
    const fs::path run_config = fs::absolute(checkpoint).parent_path().parent_path() / "config.toml";
    if (fs::exists(run_config)) default_config = run_config.string();
  }
  sim::Config config = load_preset(preset, default_config);
  check_schema(config);
  return config;
}


std::string format_number(double v) {
  return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string("nan");
}

double risk_for_display(double estimate) {
  return estimate > 0.0 || std::isnan(estimate) ? estimate : 0.0;  // -0.0 becomes +0.0 too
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

std::string scripts_dir() {
  if (const char* env = std::getenv("KERB_SCRIPTS")) return env;
  return KERB_SCRIPTS_DIR;
}

std::string python() {
  // Debian's python3-matplotlib belongs to /usr/bin/python3 (a python3 earlier on PATH, e.g.
  // pyenv's, does not see Debian's packages).
  if (const char* env = std::getenv("KERB_PYTHON")) return env;
  return fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}

std::string shell_quote(const std::string& s) {
  std::string out;
  out.reserve(s.size() + 2);
  out.push_back('\'');
  for (const char c : s) {
    if (c == '\'') {
      out.append("'\\''");
    } else {
      out.push_back(c);
    }
  }
  out.push_back('\'');
  return out;
}

sim::Config load_preset(const PresetOptions& o, const std::string& default_path) {
  std::string path = o.config_path;
  if (!path.empty() && !o.task.empty()) throw sim::ConfigError("give either --config or --task, not both");
  if (path.empty() && o.task.empty() && !default_path.empty()) path = default_path;
  if (path.empty())
    path = tasks::preset_path(o.task.empty() ? "lane_keeping" : o.task);
  sim::Config config = sim::Config::load(path);
  for (const auto& assignment : o.overrides) config.set_override(assignment);
  return config;
}

int run_train(const TrainOptions& o) {
  // First of all, so that a signal during the set-up is not lost: the run then stops before its
  // first update (the flag is read at every iteration boundary, below).
  catch_interruptions();
  die_with_compare_parent();
  const bool resuming = !o.resume.empty();
  if (resuming == !o.out.empty())
    throw std::runtime_error("give --out DIR to start a run or --resume DIR to continue one (not both)");
  const fs::path dir(resuming ? o.resume : o.out);
  // A resumed run is the run's own: its config.toml, and the algorithm of its run.toml.
  std::optional<FolderLock> resume_lock;
  fs::path start_checkpoint;
  std::string algo = o.algo;
  sim::Config config;
  if (resuming) {
    if (!fs::exists(dir / "config.toml") || !fs::exists(dir / "run.toml"))  // before the lock creates DIR
      throw std::runtime_error(fmt::format("'{}' holds no run (no config.toml and run.toml): nothing to resume",
                                           dir.string()));
    // Held from here on, so that a process still writing the run is refused before anything is read.
    resume_lock.emplace(dir, fmt::format("kerb train --resume {}", dir.string()));
    start_checkpoint = resume_checkpoint(dir);
    config = sim::Config::load((dir / "config.toml").string());
    sim::Config run_info = sim::Config::load((dir / "run.toml").string());
    algo = run_info.get_string("algorithm", "");
  } else {
    config = load_preset(o.preset);
    if (o.seed >= 0) config.set_override(fmt::format("train.seed={}", o.seed));
    if (o.epochs >= 0) config.set_override(fmt::format("train.epochs={}", o.epochs));
  }
  check_schema(config);
  const std::unique_ptr<Task> task_runtime = load_task(config);  // its env and controller keys
  const std::string& task = task_runtime->name();
  const algorithms::TrainerConfig train = algorithms::load_trainer_config(config);
  // The policy's size, for the algorithm's optimizer state, from one probe environment.
  const auto probe = task_runtime->make_env(0, 1);
  const agents::GaussianPolicy sizes(static_cast<Eigen::Index>(probe->spec().observation_dim()),
                                     probe->spec().action_low, probe->spec().action_high, train.policy);
  std::unique_ptr<algorithms::Algorithm> algorithm = algorithms::make_algorithm(
      algo, config, sizes.param_count(), algorithms::constraints_of(train, probe->spec().risk_names));
  CheckpointSettings checkpoints;
  checkpoint_keys().read(config, checkpoints);
  const int checkpoint_every = checkpoints.every;
  config.check_all_used();
  if (!resuming) {
    if (const std::string note = defaults_note(config, task); !note.empty()) fmt::print(stderr, "kerb train: {}\n", note);
  }

  // The run folder: never overwrite a finished or running run unless asked to.
  if (!resuming && fs::exists(dir / "progress.csv") && !o.force) {
    throw std::runtime_error(
        fmt::format("run folder '{}' already holds a run (progress.csv); choose another --out "
                    "or pass --force to overwrite it",
                    dir.string()));
  }

  auto make_env = [&](std::size_t i, std::size_t n) { return task_runtime->make_env(i, n); };
  const int threads = o.threads > 0 ? o.threads : agents::ThreadPool::hardware_threads();
  // The trainer allocates every buffer of the run up front: a configuration too big for memory fails
  // here, before the run folder exists, and the error names the keys that size the buffers.
  std::optional<algorithms::Trainer> trainer_storage;
  try {
    trainer_storage.emplace(train, make_env, std::move(algorithm), threads);
  } catch (const std::bad_alloc&) {
    throw std::runtime_error(fmt::format(
        "not enough memory for the run's buffers: train.learners = {} x train.steps_per_iteration = {} "
        "samples per iteration, networks of {} policy parameters (policy.hidden, critic.hidden); lower them",
        train.learners, train.steps_per_iteration, sizes.param_count()));
  }
  algorithms::Trainer& trainer = *trainer_storage;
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
  // One process per run folder: a second kerb train (or a comparison resumed while this one runs)
  // is refused instead of writing the same files.
  std::optional<FolderLock> lock;
  if (!resuming) lock.emplace(dir, fmt::format("kerb train --out {}", dir.string()));
  if (resuming) {
    // The run goes on from its latest checkpoint; the logs keep what came before it.
    const agents::Checkpoint start = agents::load_checkpoint(start_checkpoint);
    try {
      trainer.resume(start);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(fmt::format("checkpoint '{}': cannot resume the run in '{}' from it: {}",
                                           start_checkpoint.string(), dir.string(), e.what()));
    }
    remove_partial_checkpoints(dir);
    keep_lines(dir / "progress.csv", 1 + trainer.epochs_done(),
               fmt::format("a header and {} epochs", trainer.epochs_done()));
    keep_lines(dir / "iterations.csv", trainer.iterations_done() > 0 ? 1 + trainer.iterations_done() : 0,
               fmt::format("a header and {} iterations", trainer.iterations_done()));
    if (o.video_every > 0) fs::create_directories(dir / "videos");
  } else {
    // After --init-policy is read (it may be one of them): an overwritten run's checkpoints, partial
    // checkpoint writes and videos go, so that none of them is mistaken for the new run's.
    if (o.force) remove_run_outputs(dir);
    fs::remove(dir / "INCOMPLETE");  // an overwritten run's marker
    fs::create_directories(dir / "checkpoints");
    if (o.video_every > 0) fs::create_directories(dir / "videos");

    write_file(dir / "config.toml",
               fmt::format("# The fully resolved configuration of this run (defaults included).\n{}",
                           config.to_toml()));
    const std::time_t now = std::time(nullptr);
    char started[32];
    std::strftime(started, sizeof started, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
    write_file(
        dir / "run.toml",
        fmt::format("kerb_version = \"{}\"\ngit_commit = \"{}\"\ncompiler = \"{}\"\nbuild_type = \"{}\"\n"
                    "cxx_flags = \"{}\"\nthreads = {}\nalgorithm = \"{}\"\ntask = \"{}\"\nseed = {}\n"
                    "started = \"{}\"\ninit_policy = \"{}\"\n",
                    KERB_VERSION, KERB_GIT_COMMIT, KERB_COMPILER, KERB_BUILD_TYPE, KERB_CXX_FLAGS, threads,
                    algo, task, train.seed, started, o.init_policy));
  }

  std::ofstream progress(dir / "progress.csv", resuming ? std::ios::app : std::ios::trunc);
  if (!progress) throw std::runtime_error(fmt::format("cannot write '{}'", (dir / "progress.csv").string()));
  const std::vector<algorithms::ProgressColumn> columns =
      algorithms::progress_columns(trainer.metric_names(), trainer.risk_names());
  if (!resuming) {  // a resumed run appends to the header and rows it keeps
    for (std::size_t k = 0; k < columns.size(); ++k) progress << (k ? "," : "") << columns[k].name;
    progress << "\n";
  }
  fmt::print(
      "kerb train: {} on {} | {} learners x {} steps, {} iterations per epoch, {} epochs | seed {} | {} "
      "threads "
      "| {}\n",
      algo, task, train.learners, train.steps_per_iteration, train.iterations_per_epoch, train.epochs,
      train.seed, threads, dir.string());
  if (resuming)
    fmt::print("kerb train: resuming from {} after {} epochs and {} policy updates\n", start_checkpoint.string(),
               trainer.epochs_done(), trainer.iterations_done());
  std::fflush(stdout);  // the run has set up: say so now
  // One row per iteration with the algorithm's diagnostics (CPO's case, multipliers, line search...).
  std::ofstream iterations(dir / "iterations.csv", resuming ? std::ios::app : std::ios::trunc);
  if (!iterations)
    throw std::runtime_error(fmt::format("cannot write '{}'", (dir / "iterations.csv").string()));
  trainer.on_iteration([&](std::int64_t iteration, const algorithms::UpdateDiagnostics& d) {
    if (iteration == 1) {
      iterations << "iteration,kl,entropy,surrogate_after,policy_changed";
      for (const auto& [name, value] : d.extra) iterations << "," << name;
      iterations << ",note\n";
    }
    iterations << iteration << "," << format_number(d.kl) << "," << format_number(d.entropy) << ","
               << format_number(d.surrogate_after) << "," << (d.policy_changed ? 1 : 0);
    for (const auto& [name, value] : d.extra) iterations << "," << format_number(value);
    std::string note = d.note;  // CSV-quoted
    for (std::size_t k = 0; (k = note.find('"', k)) != std::string::npos; k += 2) note.insert(k, 1, '"');
    iterations << ",\"" << note << "\"\n";
  });
  // Ctrl-C, SIGTERM or SIGHUP stop the run at the next iteration boundary.
  trainer.set_stop_flag(&interruption_flag());
  // The epoch lines' elapsed time and estimate count this process's epochs (a resumed run's too).
  const auto run_start = std::chrono::steady_clock::now();
  const std::int64_t epochs_before = trainer.epochs_done();
  trainer.run([&](const algorithms::EpochStats& s, const algorithms::Trainer& t) {
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const double v = columns[k].value(s);
      progress << (k ? "," : "") << (columns[k].integer ? fmt::format("{}", static_cast<std::int64_t>(v)) : format_number(v));
    }
    progress << "\n";
    progress.flush();
    iterations.flush();
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
    fmt::print(
        "epoch {:4d}/{} | steps {:8d} | return {:9.2f} | risk {:7.3f} | violations {:3d} | eval return "
        "{:8.2f} "
        "| kl {:.1e} | {:6.0f} steps/s | {}\n",
        s.epoch, train.epochs, s.env_steps, s.mean_return, risk_for_display(s.risk_estimate), s.violations,
        s.eval_return, s.kl, s.steps_per_second,
        train_progress(elapsed, epochs_time_left(elapsed, s.epoch - epochs_before, train.epochs - s.epoch)));
    std::fflush(stdout);
    if (o.video_every > 0 && (s.epoch % o.video_every == 0 || s.epoch == train.epochs)) {
      // The same starts every time (the run's seed), so that videos of different epochs compare.
      const agents::Checkpoint current = t.checkpoint();
      const ObservationPolicy policy = mean_action_policy(current);
      render::VideoSettings settings;
      settings.camera = render::parse_camera(o.camera);
      settings.width = 800;
      settings.height = 600;
      settings.frames_per_step = 2;
      settings.label = algo;
      settings.epoch = s.epoch;
      const fs::path video = dir / "videos" / fmt::format("epoch_{:04d}.mp4", s.epoch);
      const render::RenderSummary r =
          render::render_task_learners(*task_runtime, policy, train.learners, train.seed, settings, video.string());
      fmt::print("  video {} ({} frames, {:.1f} s)\n", r.path, r.frames, r.seconds);
    }
    if (checkpoint_every > 0 && s.epoch % checkpoint_every == 0) {
      agents::save_checkpoint(dir / "checkpoints" / fmt::format("epoch_{:04d}.kerbckpt", s.epoch),
                              t.checkpoint());
    }
  });
  if (trainer.stopped()) {
    // What was trained is kept, under a name that does not claim the run finished.
    progress.flush();
    iterations.flush();
    const int signal = interruption_signal();
    const fs::path kept = dir / "checkpoints" / "interrupted.kerbckpt";
    agents::save_checkpoint(kept, trainer.checkpoint());
    write_file(dir / "INCOMPLETE",
               fmt::format("interrupted by {} after {} of {} epochs ({} policy updates); progress.csv holds "
                           "the finished epochs, checkpoints/interrupted.kerbckpt the run after the last "
                           "update. Continue it with: kerb train --resume {}\n",
                           signal_name(signal), trainer.epochs_done(), train.epochs, trainer.iterations_done(),
                           dir.string()));
    fmt::print(
        "kerb train: interrupted by {} after {} of {} epochs ({} policy updates); the run so far is in "
        "{}, progress.csv holds the finished epochs, and {} marks the run as incomplete. Continue it with "
        "kerb train --resume {} (or train again with --force to start it over).\n",
        signal_name(signal), trainer.epochs_done(), train.epochs, trainer.iterations_done(), kept.string(),
        (dir / "INCOMPLETE").string(), dir.string());
    std::fflush(stdout);
    return 128 + signal;
  }
  agents::save_checkpoint(dir / "checkpoints" / "final.kerbckpt", trainer.checkpoint(true));
  // The run is complete: an interruption's marker and checkpoint (of a resumed run) no longer apply.
  fs::remove(dir / "checkpoints" / "interrupted.kerbckpt");
  fs::remove(dir / "INCOMPLETE");
  fmt::print("kerb train: done; progress {}, checkpoint {}\n", (dir / "progress.csv").string(),
             (dir / "checkpoints" / "final.kerbckpt").string());
  return 0;
}

ObservationPolicy mean_action_policy(const agents::Checkpoint& checkpoint) {
  auto ws = std::make_shared<agents::PolicyWorkspace>();
  auto state = std::make_shared<Eigen::MatrixXd>(checkpoint.policy.observation_dim(), 1);
  return [&checkpoint, ws, state](std::span<const double> observation, std::span<double> action) {
    for (Eigen::Index k = 0; k < state->rows(); ++k)
      (*state)(k, 0) = observation[static_cast<std::size_t>(k)];
    if (checkpoint.normalizer) checkpoint.normalizer->normalize(*state, *state);
    const Eigen::MatrixXd& mean = checkpoint.policy.mean_action(*state, *ws);
    for (Eigen::Index k = 0; k < mean.rows(); ++k) action[static_cast<std::size_t>(k)] = mean(k, 0);
  };
}

int run_checkpoint_eval(const CheckpointEvalOptions& o) {
  // A checkpoint inside a run folder evaluates on that run's configuration unless told otherwise.
  sim::Config config = load_config_for(o.preset, o.checkpoint);
  const std::unique_ptr<Task> task = load_task(config);
  read_training_keys(config);  // the rest is read (so every key is checked), then unused here
  config.check_all_used();
  const agents::Checkpoint checkpoint = agents::load_checkpoint(o.checkpoint);
  const auto probe = task->make_env(0, 1);
  const auto& policy = checkpoint.policy;
  if (policy.observation_dim() != static_cast<Eigen::Index>(probe->spec().observation_dim()) ||
      policy.action_dim() != static_cast<Eigen::Index>(probe->spec().action_dim())) {
    throw std::runtime_error(
        fmt::format("checkpoint '{}': its policy has {} observations and {} actions, the task {} "
                    "and {}",
                    o.checkpoint, policy.observation_dim(), policy.action_dim(),
                    probe->spec().observation_dim(), probe->spec().action_dim()));
  }
  const ObservationPolicy act = mean_action_policy(checkpoint);
  print_policy(*task,
      fmt::format("kerb eval: task {} | checkpoint {} (mean action)", task->name(), o.checkpoint), act,
      o.episodes, o.seed, o.episodes_csv);
  return 0;
}

int run_inspect(const InspectOptions& o) {
  const agents::Checkpoint checkpoint = agents::load_checkpoint(o.checkpoint);
  const auto& policy = checkpoint.policy;
  const Eigen::Index dim = policy.observation_dim();
  Eigen::MatrixXd states(dim, static_cast<Eigen::Index>(o.observations.size()));
  for (std::size_t k = 0; k < o.observations.size(); ++k) {
    std::vector<double> values;
    std::size_t begin = 0;
    const std::string& text = o.observations[k];
    while (begin <= text.size()) {
      const std::size_t end = std::min(text.find(',', begin), text.size());
      const std::string cell = text.substr(begin, end - begin);
      char* stop = nullptr;
      const double v = std::strtod(cell.c_str(), &stop);
      if (cell.empty() || stop != cell.c_str() + cell.size() || !std::isfinite(v))
        throw std::runtime_error(fmt::format("--observation '{}': '{}' is not a number", text, cell));
      values.push_back(v);
      begin = end + 1;
    }
    if (static_cast<Eigen::Index>(values.size()) != dim)
      throw std::runtime_error(fmt::format("--observation '{}': {} values, the policy of '{}' takes {}", text,
                                           values.size(), o.checkpoint, dim));
    for (Eigen::Index i = 0; i < dim; ++i)
      states(i, static_cast<Eigen::Index>(k)) = values[static_cast<std::size_t>(i)];
  }
  Eigen::MatrixXd normalized = states;
  if (checkpoint.normalizer) checkpoint.normalizer->normalize(normalized, normalized);
  agents::PolicyWorkspace ws;
  policy.forward(normalized, ws);
  fmt::print("kerb inspect: {} | {} observations -> {} actions: mean and std of each action entry\n",
             o.checkpoint, dim, policy.action_dim());
  for (Eigen::Index k = 0; k < states.cols(); ++k) {
    fmt::print("  observation {:<24}", o.observations[static_cast<std::size_t>(k)]);
    for (Eigen::Index a = 0; a < policy.action_dim(); ++a)
      fmt::print(" | mean {:+.5f} std {:.5f}", ws.mean(a, k), ws.stddev(a, k));
    fmt::print("\n");
  }
  return 0;
}

}  // namespace kerb::cli
