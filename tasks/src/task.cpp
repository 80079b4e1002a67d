// The task registry and the two tasks (see task.hpp).
#include "kerb/tasks/task.hpp"

#include <algorithm>
#include <array>
#include <filesystem>
#include <limits>
#include <string>
#include <utility>

#include "kerb/studies/intersection_evaluation.hpp"
#include "kerb/studies/lane_keeping_evaluation.hpp"

namespace kerb::tasks {

const sim::KeyTable<PresetHeader>& task_keys() {
  static const sim::KeyTable<PresetHeader> keys = [] {
    std::vector<std::pair<std::string, std::string>> names;
    for (const std::string& name : task_names()) names.emplace_back(name, name);
    return sim::KeyTable<PresetHeader>().choice("task", &PresetHeader::task, names,
                                                "the task the preset configures (docs/tasks.md)");
  }();
  return keys;
}

const sim::KeyTable<PresetHeader>& schema_keys() {
  static const sim::KeyTable<PresetHeader> keys = sim::KeyTable<PresetHeader>().integer(
      "schema_version", &PresetHeader::schema_version, 0, 1000000, "",
      "the preset format the file follows (this kerb reads 1)");
  return keys;
}

void check_schema(sim::Config& config) {
  PresetHeader header;
  schema_keys().read(config, header);
  if (header.schema_version != kSchemaVersion) {
    throw sim::ConfigError("config file '" + config.source() + "': key 'schema_version': " +
                           std::to_string(header.schema_version) + " is not supported (this kerb reads " +
                           std::to_string(kSchemaVersion) + ")");
  }
}

LaneKeepingTask::LaneKeepingTask(sim::Config& config)
    : setup_(sim::load_lane_keeping(config)), baseline_(sim::load_lane_keeping_baseline(config)) {
  spec_ = make_env(0, 1)->spec();
}

std::unique_ptr<sim::Env> LaneKeepingTask::make_env(std::size_t index, std::size_t count) const {
  sim::LaneKeepingConfig c = setup_.env;
  if (index < count) {  // learner i starts on its own stretch of the loop; evaluation anywhere
    c.start_stretch_count = static_cast<int>(count);
    c.start_stretch_index = static_cast<int>(index);
  }
  return std::make_unique<sim::LaneKeepingEnv>(setup_.road, setup_.vehicle, c);
}

void LaneKeepingTask::expert_action(const sim::Env&, std::span<const double> observation,
                                    std::span<double> action) const {
  action[0] = baseline_.steer_rad(observation[0], observation[1]);  // observation {d, e}
}

PolicyEvaluation LaneKeepingTask::evaluate(const ObservationPolicy& policy, int episodes, std::uint64_t seed) const {
  const studies::LaneKeepingEvaluation ev =
      studies::evaluate_lane_keeping(setup_, steer_of(&policy), episodes, seed);
  return {ev.episodes, ev.mean_return, ev.std_return,
          ev.episodes > 0 ? static_cast<double>(ev.departures) / ev.episodes : 0.0,
          std::numeric_limits<double>::quiet_NaN()};
}

sim::LaneKeepingPolicy LaneKeepingTask::steer_of(const ObservationPolicy* policy) const {
  if (!policy) return [b = baseline_](double d, double e) { return b.steer_rad(d, e); };
  return [policy](double d, double e) {
    const std::array<double, 2> observation{d, e};
    std::array<double, 1> action{};
    (*policy)(observation, action);
    return action[0];
  };
}

IntersectionTask::IntersectionTask(sim::Config& config)
    : setup_(sim::load_intersection(config)),
      baseline_params_(sim::load_intersection_baseline(config)),
      baseline_(setup_, baseline_params_) {
  spec_ = make_env(0, 1)->spec();
}

std::unique_ptr<sim::Env> IntersectionTask::make_env(std::size_t, std::size_t) const {
  return std::make_unique<sim::IntersectionEnv>(setup_);
}

void IntersectionTask::expert_action(const sim::Env& env, std::span<const double>, std::span<double> action) const {
  const auto& crossing = dynamic_cast<const sim::IntersectionEnv&>(env);
  const std::array<double, sim::kIntersectionVehicles> a = baseline_.accelerations(crossing.state());
  std::copy(a.begin(), a.end(), action.begin());
}

PolicyEvaluation IntersectionTask::evaluate(const ObservationPolicy& policy, int episodes, std::uint64_t seed) const {
  const studies::IntersectionEvaluation ev =
      studies::evaluate_intersection(setup_, accelerate_of(&policy), episodes, seed);
  const double n = std::max(ev.episodes, 1);
  return {ev.episodes, ev.mean_return, ev.std_return, static_cast<double>(ev.collisions) / n,
          static_cast<double>(ev.successes) / n};
}

sim::IntersectionPolicy IntersectionTask::accelerate_of(const ObservationPolicy* policy) const {
  if (!policy) {
    return [this](std::span<const double>, const sim::IntersectionState& state) {
      return baseline_.accelerations(state);
    };
  }
  return [policy](std::span<const double> observation, const sim::IntersectionState&) {
    std::array<double, sim::kIntersectionVehicles> action{};
    (*policy)(observation, action);
    return action;
  };
}

const std::vector<std::string>& task_names() {
  static const std::vector<std::string> names{"lane_keeping", "intersection"};
  return names;
}

std::string preset_path(const std::string& name) { return sim::assets_dir() + "/presets/" + name + ".toml"; }

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> found;
    std::error_code error;
    for (const auto& entry : std::filesystem::directory_iterator(sim::assets_dir() + "/presets", error)) {
      if (entry.path().extension() == ".toml") found.push_back(entry.path().stem().string());
    }
    std::sort(found.begin(), found.end());
    return found;
  }();
  return names;
}

std::vector<std::string> preset_names(const std::string& task) {
  std::vector<std::string> names;
  for (const std::string& name : preset_names()) {
    try {
      sim::Config preset = sim::Config::load(preset_path(name));
      if (preset.get_string("task", PresetHeader{}.task) == task) names.push_back(name);
    } catch (const sim::ConfigError&) {
      names.push_back(name);  // offered, so that whatever loads it says what is wrong with it
    }
  }
  return names;
}

std::unique_ptr<Task> load_task(sim::Config& config) {
  PresetHeader header;
  task_keys().read(config, header);
  if (header.task == "intersection") return std::make_unique<IntersectionTask>(config);
  return std::make_unique<LaneKeepingTask>(config);
}

}  // namespace kerb::tasks
