// The tasks as the CLI drives them: lane keeping and the intersection crossing behind one small
// interface (their environments for the learners, and their evaluation printouts).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "kerb/render/episode.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"

namespace kerb::cli {

/// A controller from an observation (as the environment gives it) to an action.
using ObservationPolicy = std::function<void(std::span<const double> observation, std::span<double> action)>;

/// A policy's headline evaluation numbers, comparable across tasks (kerb compare's final evaluation).
struct PolicyEvaluation {
  int episodes = 0;                     ///< episodes run
  double mean_return = 0.0;             ///< mean undiscounted episode return
  double std_return = 0.0;              ///< standard deviation of the episode returns
  double violations_per_episode = 0.0;  ///< lane departures or collisions per episode
  double success_rate = 0.0;            ///< share of episodes that succeeded; nan for a task without success
};

/// One task, loaded from a preset.
class Task {
 public:
  virtual ~Task() = default;
  /// The preset's `task` value ("lane_keeping", "intersection").
  virtual const std::string& name() const = 0;
  /// The environment of learner `index` of `count` (index == count: the evaluation environment).
  virtual std::unique_ptr<sim::Env> make_env(std::size_t index, std::size_t count) const = 0;
  /// Evaluates the task's controller `controller` ("baseline"; the intersection also has "optimum",
  /// the search for the best collision-free plan of every start) and prints the metrics. Throws
  /// sim::ConfigError for a controller the task does not have. A non-empty `episodes_csv` also gets
  /// one row per episode (the intersection only; ConfigError for lane keeping).
  virtual void print_controller(const std::string& controller, int episodes, std::uint64_t seed,
                                const std::string& episodes_csv) const = 0;
  /// Writes the task's baseline controller's action for `env`'s current state (env made by
  /// make_env(); observation the one it last wrote): the expert `kerb clone` imitates.
  virtual void expert_action(const sim::Env& env, std::span<const double> observation,
                             std::span<double> action) const = 0;
  /// Evaluates `policy` (mean actions) on `episodes` starts from `seed`, as print_policy does.
  virtual PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes,
                                    std::uint64_t seed) const = 0;
  /// Evaluates `policy` and prints the metrics under `header` (and `episodes_csv` as print_controller).
  virtual void print_policy(const std::string& header, const ObservationPolicy& policy, int episodes,
                            std::uint64_t seed, const std::string& episodes_csv) const = 0;
  /// Renders `episodes` episodes of `policy` (nullptr: the task's baseline controller) into the
  /// video `path`, and a still into `still_png` when it is not empty.
  virtual render::RenderSummary render(const ObservationPolicy* policy, int episodes, std::uint64_t seed,
                                       const render::VideoSettings& settings, const std::string& path,
                                       const std::string& still_png) const = 0;
  /// The training video: one episode per parallel learner, side by side.
  virtual render::RenderSummary render_learners(const ObservationPolicy& policy, int learners,
                                                std::uint64_t seed, const render::VideoSettings& settings,
                                                const std::string& path) const = 0;
};

/// Names load_task() knows.
const std::vector<std::string>& task_names();

/// The shipped presets `--task NAME` selects: the names of assets/presets/*.toml, sorted (each names
/// its task in its `task` key, e.g. intersection_paper is the intersection at the paper's settings).
const std::vector<std::string>& preset_names();

/// The shipped presets whose `task` key is `task` (lane_keeping: lane_keeping and
/// lane_keeping_validity), sorted: what --task offers a verb that runs only that task.
std::vector<std::string> preset_names(const std::string& task);

/// Reads the preset's `task` key and that task's [env] and [controller] sections. Throws
/// sim::ConfigError naming the key (or the layout's / road's file and field).
std::unique_ptr<Task> load_task(sim::Config& config);

}  // namespace kerb::cli
