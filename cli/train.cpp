// kerb train and kerb eval --checkpoint.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

#include "commands.hpp"
#include "interruption.hpp"
#include "progress_time.hpp"
#include "render_module.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/mpi/world.hpp"
#include "kerb/training/run.hpp"
#include "tasks.hpp"

namespace kerb::cli {

namespace fs = std::filesystem;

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

double risk_for_display(double estimate) {
  return estimate > 0.0 || std::isnan(estimate) ? estimate : 0.0;  // -0.0 becomes +0.0 too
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

int run_train(const TrainOptions& o) {
  // First of all, so that a signal during the set-up is not lost: the run then stops before its
  // first update (the flag is read at every iteration boundary).
  catch_interruptions();
  die_with_compare_parent();
  training::RunHooks hooks;
  hooks.say = [](const std::string& line) {
    fmt::print("{}\n", line);
    std::fflush(stdout);
  };
  hooks.note = [](const std::string& line) { fmt::print(stderr, "{}\n", line); };
  hooks.on_epoch = [](const training::EpochReport& r) {
    const algorithms::EpochStats& s = r.stats;
    const int epochs = r.trainer.config().epochs;
    fmt::print(
        "epoch {:4d}/{} | steps {:8d} | return {:9.2f} | risk {:7.3f} | violations {:3d} | eval return "
        "{:8.2f} "
        "| kl {:.1e} | {:6.0f} steps/s | {}\n",
        s.epoch, epochs, s.env_steps, s.mean_return, risk_for_display(s.risk_estimate), s.violations,
        s.eval_return, s.kl, s.steps_per_second,
        train_progress(r.elapsed_s, epochs_time_left(r.elapsed_s, s.epoch - r.epochs_before, epochs - s.epoch)));
    std::fflush(stdout);
  };
  // The renderer is loaded only by a run that draws, before it trains.
  const RenderModule* renderer = o.video_every > 0 ? &render_module() : nullptr;
  hooks.render_video = [&o, renderer](const training::VideoRequest& v) {
    const agents::Checkpoint current = v.trainer.checkpoint();
    const ObservationPolicy policy = mean_action_policy(current);
    render::VideoSettings settings;
    settings.camera = renderer->parse_camera(o.camera);
    settings.width = 800;
    settings.height = 600;
    settings.frames_per_step = 2;
    settings.label = v.algorithm;
    settings.epoch = v.epoch;
    const algorithms::TrainerConfig& train = v.trainer.config();
    const render::RenderSummary r =
        renderer->render_task_learners(v.task, policy, train.learners, train.seed, settings, v.path.string());
    fmt::print("  video {} ({} frames, {:.1f} s)\n", r.path, r.frames, r.seconds);
  };
  // Ctrl-C, SIGTERM or SIGHUP stop the run at the next iteration boundary.
  hooks.stop_flag = &interruption_flag();
  hooks.stop_cause = [] { return std::string(signal_name(interruption_signal())); };
  // Under mpirun the ranks train the run together (one thread each unless --threads says otherwise).
  const mpi::WorldCollective world;
  training::RunOptions run = o;
  if (world.size() > 1) {
    if (o.video_every > 0)
      throw std::runtime_error("--video-every: kerb train over MPI ranks renders no videos (render the "
                               "run's checkpoints afterwards with kerb render)");
    run.collective = &world;
    if (o.threads == 0) run.threads = 1;
    if (world.rank() == 0 && run.threads > mpi::bound_cores())
      fmt::print(stderr,
                 "kerb train: note: each rank runs {} threads but mpirun bound it to {} core(s); give mpirun "
                 "--bind-to none or --map-by slot:PE={} (one rank's threads on as many cores)\n",
                 run.threads, mpi::bound_cores(), run.threads);
  }
  const training::RunResult result = training::train_run(run, hooks);
  return result.stopped ? 128 + interruption_signal() : 0;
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
