// kerb clone: behaviour cloning of the task's baseline controller with DAgger (see
// kerb/algorithms/behaviour_cloning.hpp). It answers whether the policy network can represent a good
// controller at all, apart from whether exploration and optimization find one.
#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "commands.hpp"
#include "kerb/agents/checkpoint.hpp"
#include "kerb/algorithms/behaviour_cloning.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/rollout.hpp"
#include "tasks.hpp"

namespace kerb::cli {
namespace {

namespace fs = std::filesystem;

// Random streams of kerb clone (the policy's initialization, the episodes' starts, the minibatches).
constexpr std::uint64_t kInitStream = 1, kEpisodeStream = 2, kFitStream = 3;

/// Demonstrations: observations and the expert's actions, one column per step, growing by rounds.
struct Demonstrations {
  Eigen::MatrixXd states, actions;
  Eigen::Index size = 0;

  void append(const Eigen::VectorXd& state, const Eigen::VectorXd& action) {
    if (size == states.cols()) {  // grow geometrically: rounds append thousands of steps
      const Eigen::Index capacity = std::max<Eigen::Index>(1024, 2 * size);
      states.conservativeResize(state.size(), capacity);
      actions.conservativeResize(action.size(), capacity);
    }
    states.col(size) = state;
    actions.col(size) = action;
    ++size;
  }
};

/// What the driving controller did in one round's episodes.
struct RoundStats {
  double mean_return = 0.0;
  long violations = 0;  ///< steps with a positive risk (collisions, lane departures)
  long steps = 0;
};

}  // namespace

int run_clone(const CloneOptions& o) {
  sim::Config config = load_preset(o.preset);
  check_schema(config);
  const std::unique_ptr<Task> task = load_task(config);
  const algorithms::TrainerConfig train = read_training_keys(config);
  config.check_all_used();
  if (train.normalize_observations)
    throw sim::ConfigError(
        "train.normalize_observations: kerb clone fits a policy on the raw observations; set it to false");

  const fs::path dir(o.out);
  if (fs::exists(dir / "clone.csv") && !o.force)
    throw std::runtime_error(fmt::format(
        "folder '{}' already holds a cloned policy (clone.csv); choose another --out or pass --force",
        dir.string()));
  fs::create_directories(dir / "checkpoints");
  write_file(dir / "config.toml",
             fmt::format("# The fully resolved configuration of this cloned policy (defaults included).\n{}",
                         config.to_toml()));

  const std::unique_ptr<sim::Env> env = task->make_env(0, 1);
  const sim::EnvSpec& spec = env->spec();
  agents::GaussianPolicy policy = algorithms::make_policy(spec, train);
  sim::Rng init(o.seed, kInitStream), episodes(o.seed, kEpisodeStream), fit_rng(o.seed, kFitStream);
  policy.init(init);
  agents::AdamConfig adam_config;
  adam_config.learning_rate = o.fit.learning_rate;
  agents::Adam adam(policy.param_count(), adam_config);

  Eigen::VectorXd obs(static_cast<Eigen::Index>(spec.observation_dim()));
  Eigen::VectorXd expert(static_cast<Eigen::Index>(spec.action_dim()));
  Eigen::VectorXd risk(static_cast<Eigen::Index>(spec.risk_dim()));
  Eigen::MatrixXd state(obs.size(), 1);
  Eigen::VectorXd action(expert.size());
  agents::PolicyWorkspace ws;
  Demonstrations data;
  auto span_of = [](Eigen::VectorXd& v) {
    return std::span<double>(v.data(), static_cast<std::size_t>(v.size()));
  };

  // The rollout steps in obs, action and risk: the driver below reads and writes them as Eigen vectors.
  sim::Rollout rollout(*env, span_of(obs), span_of(action), span_of(risk));

  // One round: `o.episodes` episodes driven by the expert (round 0) or the fitted policy's mean action
  // (DAgger), every visited state labelled with the expert's action.
  auto run_round = [&](bool expert_drives) {
    RoundStats stats;
    double total_return = 0.0;
    const auto drive = [&](std::span<const double>, std::span<double>) {
      task->expert_action(*env, span_of(obs), span_of(expert));
      data.append(obs, expert);
      if (expert_drives) {
        action = expert;
      } else {
        state.col(0) = obs;
        action = policy.mean_action(state, ws).col(0);
      }
    };
    const auto count = [&](const sim::RolloutStep& step) {
      total_return += step.result.reward;
      stats.violations += risk.sum() > 0.0 ? 1 : 0;
      ++stats.steps;
    };
    for (int k = 0; k < o.episodes; ++k) {
      if (rollout.run(episodes.next_u64(), drive, count).end == sim::RolloutEnd::kFailed)
        throw std::runtime_error("kerb clone: the fitted policy's action is not finite");
    }
    stats.mean_return = total_return / o.episodes;
    return stats;
  };

  std::ofstream csv(dir / "clone.csv", std::ios::trunc);
  if (!csv) throw std::runtime_error(fmt::format("cannot write '{}'", (dir / "clone.csv").string()));
  csv << "round,driver,samples,driver_return,driver_violations,fit_loss\n";
  fmt::print(
      "kerb clone: {} | the baseline controller, {} episodes per round, {} DAgger rounds | seed {} | {}\n",
      task->name(), o.episodes, o.rounds, o.seed, dir.string());
  for (int round = 0; round <= o.rounds; ++round) {
    const bool expert_drives = round == 0;
    const RoundStats driven = run_round(expert_drives);
    const double loss = algorithms::fit_mean_action(policy, data.states.leftCols(data.size),
                                                    data.actions.leftCols(data.size), adam, o.fit, fit_rng);
    const char* driver = expert_drives ? "expert" : "policy";
    csv << fmt::format("{},{},{},{},{},{}\n", round, driver, data.size, format_number(driven.mean_return),
                       driven.violations, format_number(loss));
    csv.flush();
    fmt::print(
        "round {:3d} | driven by the {} | return {:8.2f} | violations {:4d} | {:7d} samples | fit loss "
        "{:.3e}\n",
        round, driver, driven.mean_return, driven.violations, data.size, loss);
  }
  agents::save_checkpoint(dir / "checkpoints" / "final.kerbckpt",
                          agents::Checkpoint{policy, std::nullopt, {}, {}, {}, agents::kCheckpointFormatVersion});
  const agents::Checkpoint saved{policy, std::nullopt, {}, {}, {}, agents::kCheckpointFormatVersion};
  print_policy(*task, fmt::format("kerb clone: the fitted policy's mean action, task {}", task->name()),
                     mean_action_policy(saved), o.eval_episodes, o.eval_seed, "");
  fmt::print("kerb clone: done; checkpoint {}\n", (dir / "checkpoints" / "final.kerbckpt").string());
  return 0;
}

}  // namespace kerb::cli
