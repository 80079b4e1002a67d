// The tasks as a library: every task kerb knows (lane keeping, the intersection crossing) behind one
// interface, loaded from a preset: its spec, its environments, its controllers and its evaluation.
// The CLI, the Python module, the tests and the benchmarks reach the tasks here; printing and
// rendering are layers above (cli/, render/).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/keys.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace kerb::tasks {

/// The preset format this kerb reads (schema_version).
inline constexpr std::int64_t kSchemaVersion = 1;

/// The keys every preset may hold whatever its task.
struct PresetHeader {
  std::string task = "lane_keeping";             ///< which task the preset configures
  std::int64_t schema_version = kSchemaVersion;  ///< the preset format the file follows
};

/// The task key (task).
const sim::KeyTable<PresetHeader>& task_keys();
/// The preset format key (schema_version).
const sim::KeyTable<PresetHeader>& schema_keys();
/// Reads schema_version and throws sim::ConfigError naming the file unless it is kSchemaVersion.
void check_schema(sim::Config& config);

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
  /// The environments' spec (sizes, bounds, names), known without making an environment.
  const sim::EnvSpec& spec() const { return spec_; }
  /// The environment of learner `index` of `count` (index == count: the evaluation environment).
  virtual std::unique_ptr<sim::Env> make_env(std::size_t index, std::size_t count) const = 0;
  /// The task's controllers by name ("baseline"; the intersection also has "optimum", a search).
  virtual std::vector<std::string> controllers() const = 0;
  /// Writes the task's baseline controller's action for `env`'s current state (env made by
  /// make_env(); observation the one it last wrote): the expert `kerb clone` imitates.
  virtual void expert_action(const sim::Env& env, std::span<const double> observation,
                             std::span<double> action) const = 0;
  /// Evaluates `policy` (mean actions) on `episodes` starts from `seed` (episode k's reset seed is the
  /// k-th draw of sim::Rng(seed)).
  virtual PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes, std::uint64_t seed) const = 0;

 protected:
  sim::EnvSpec spec_;  ///< set by the concrete task's constructor
};

/// Lane keeping on a closed-loop road (the paper's first task).
class LaneKeepingTask final : public Task {
 public:
  /// Reads [env] (road, vehicle) and [controller]. Throws sim::ConfigError naming the key.
  explicit LaneKeepingTask(sim::Config& config);
  const std::string& name() const override { return name_; }
  /// Learner i of n starts on its own stretch of the loop; the evaluation environment anywhere.
  std::unique_ptr<sim::Env> make_env(std::size_t index, std::size_t count) const override;
  std::vector<std::string> controllers() const override { return {"baseline"}; }
  void expert_action(const sim::Env& env, std::span<const double> observation,
                     std::span<double> action) const override;
  PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes, std::uint64_t seed) const override;
  /// The road, vehicle and environment settings.
  const sim::LaneKeepingSetup& setup() const { return setup_; }
  /// The baseline controller.
  const sim::LaneKeepingBaseline& baseline() const { return baseline_; }
  /// The steer of `policy` (nullptr: the baseline controller) from the observation {d, e}.
  sim::LaneKeepingPolicy steer_of(const ObservationPolicy* policy) const;

 private:
  std::string name_ = "lane_keeping";
  sim::LaneKeepingSetup setup_;
  sim::LaneKeepingBaseline baseline_;
};

/// Three vehicles crossing an unsignalized intersection (the paper's second task).
class IntersectionTask final : public Task {
 public:
  /// Reads [env] (the layout) and [controller]. Throws sim::ConfigError naming the key or the layout's
  /// file and field.
  explicit IntersectionTask(sim::Config& config);
  const std::string& name() const override { return name_; }
  std::unique_ptr<sim::Env> make_env(std::size_t index, std::size_t count) const override;
  std::vector<std::string> controllers() const override { return {"baseline", "optimum"}; }
  void expert_action(const sim::Env& env, std::span<const double> observation,
                     std::span<double> action) const override;
  PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes, std::uint64_t seed) const override;
  /// The layout and environment settings.
  const sim::IntersectionSetup& setup() const { return setup_; }
  /// The reservation planner's settings.
  const sim::IntersectionBaselineParams& baseline_params() const { return baseline_params_; }
  /// The reservation planner.
  const sim::IntersectionBaseline& baseline() const { return baseline_; }
  /// `policy` (or, with nullptr, the planner) as the intersection's policy type.
  sim::IntersectionPolicy accelerate_of(const ObservationPolicy* policy) const;

 private:
  std::string name_ = "intersection";
  sim::IntersectionSetup setup_;
  sim::IntersectionBaselineParams baseline_params_;
  sim::IntersectionBaseline baseline_;
};

/// Names load_task() knows.
const std::vector<std::string>& task_names();

/// The shipped presets: the names of assets/presets/*.toml, sorted (each names its task in its
/// `task` key, e.g. intersection_paper is the intersection at the paper's settings).
const std::vector<std::string>& preset_names();

/// The shipped presets whose `task` key is `task` (lane_keeping: lane_keeping and
/// lane_keeping_validity), sorted.
std::vector<std::string> preset_names(const std::string& task);

/// The file of the shipped preset `name` (assets/presets/NAME.toml; it need not exist).
std::string preset_path(const std::string& name);

/// Reads the preset's `task` key and that task's [env] and [controller] sections. Throws
/// sim::ConfigError naming the key (or the layout's / road's file and field).
std::unique_ptr<Task> load_task(sim::Config& config);

}  // namespace kerb::tasks
