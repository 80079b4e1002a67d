#include "kerb/tasks/task.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "kerb/sim/rng.hpp"

namespace kerb::tasks {
namespace {

std::unique_ptr<Task> shipped(const std::string& preset) {
  sim::Config config = sim::Config::load(preset_path(preset));
  check_schema(config);
  return load_task(config);
}

// Every shipped preset loads as the task its `task` key names, and its spec (known without making an
// environment) is that of every environment it makes.
TEST(Tasks, EveryShippedPresetLoadsWithTheSpecOfItsEnvironments) {
  ASSERT_FALSE(preset_names().empty());
  for (const std::string& name : preset_names()) {
    SCOPED_TRACE(name);
    const std::unique_ptr<Task> task = shipped(name);
    EXPECT_NE(std::find(task_names().begin(), task_names().end(), task->name()), task_names().end());
    const auto names = preset_names(task->name());
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end());
    for (const std::size_t index : {std::size_t{0}, std::size_t{3}, std::size_t{4}}) {
      const auto env = task->make_env(index, 4);
      const sim::EnvSpec& s = env->spec();
      EXPECT_EQ(s.name, task->spec().name);
      EXPECT_EQ(s.observation_names, task->spec().observation_names);
      EXPECT_EQ(s.action_names, task->spec().action_names);
      EXPECT_EQ(s.risk_names, task->spec().risk_names);
      EXPECT_EQ(s.action_low, task->spec().action_low);
      EXPECT_EQ(s.action_high, task->spec().action_high);
      EXPECT_EQ(s.max_episode_steps, task->spec().max_episode_steps);
    }
    EXPECT_FALSE(task->controllers().empty());
    EXPECT_EQ(task->controllers().front(), "baseline");
  }
}

// The evaluation of a policy is the task's own: the baseline controller as a policy (its expert actions)
// evaluates as the baseline, and a seed fixes the result.
TEST(Tasks, EvaluatingTheExpertAsAPolicyIsDeterministicInTheSeed) {
  for (const std::string name : {"lane_keeping", "intersection"}) {
    SCOPED_TRACE(name);
    const std::unique_ptr<Task> task = shipped(name);
    // A policy of the observation alone: lane keeping's baseline needs no more than {d, e}.
    if (name == "lane_keeping") {
      const auto* lane = dynamic_cast<const LaneKeepingTask*>(task.get());
      ASSERT_NE(lane, nullptr);
      const ObservationPolicy expert = [lane](std::span<const double> o, std::span<double> a) {
        a[0] = lane->baseline().steer_rad(o[0], o[1]);
      };
      const PolicyEvaluation a = task->evaluate(expert, 3, 7);
      const PolicyEvaluation b = task->evaluate(expert, 3, 7);
      EXPECT_EQ(a.episodes, 3);
      EXPECT_EQ(a.mean_return, b.mean_return);
      EXPECT_TRUE(std::isnan(a.success_rate));  // lane keeping has no success
    }
    const ObservationPolicy still = [](std::span<const double>, std::span<double> a) {
      std::fill(a.begin(), a.end(), 0.0);
    };
    const PolicyEvaluation a = task->evaluate(still, 5, 3);
    const PolicyEvaluation b = task->evaluate(still, 5, 3);
    const PolicyEvaluation other = task->evaluate(still, 5, 4);
    EXPECT_EQ(a.mean_return, b.mean_return);
    EXPECT_NE(a.mean_return, other.mean_return);
  }
}

// Bad presets are refused naming the key: an unknown task, another schema version.
TEST(Tasks, BadPresetsAreRefusedNamingTheKey) {
  sim::Config unknown = sim::Config::parse("task = \"parking\"\n", "bad.toml", ".");
  try {
    load_task(unknown);
    ADD_FAILURE() << "loaded the task parking";
  } catch (const sim::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("task"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("parking"), std::string::npos) << e.what();
  }
  sim::Config future = sim::Config::parse("schema_version = 2\n", "future.toml", ".");
  try {
    check_schema(future);
    ADD_FAILURE() << "accepted schema_version 2";
  } catch (const sim::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("future.toml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("schema_version"), std::string::npos) << e.what();
  }
  sim::Config empty;
  EXPECT_EQ(load_task(empty)->name(), "lane_keeping");  // the default task
}

}  // namespace
}  // namespace kerb::tasks
