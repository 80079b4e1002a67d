// The tasks as the CLI prints them: kerb eval's reports of a controller or a policy on any task
// (the tasks themselves are the library kerb::tasks; their videos kerb::render's task layer).
#pragma once

#include <cstdint>
#include <string>

#include "kerb/tasks/task.hpp"

namespace kerb::cli {

using tasks::load_task;
using tasks::ObservationPolicy;
using tasks::PolicyEvaluation;
using tasks::preset_names;
using tasks::Task;
using tasks::task_names;

/// Evaluates the task's controller `controller` (one of task.controllers(): "baseline"; the
/// intersection also has "optimum", the search for the best collision-free plan of every start) and
/// prints the metrics. Throws sim::ConfigError for a controller the task does not have. A non-empty
/// `episodes_csv` also gets one row per episode (the intersection only; ConfigError for lane keeping).
void print_controller(const Task& task, const std::string& controller, int episodes, std::uint64_t seed,
                      const std::string& episodes_csv);

/// Evaluates `policy` (mean actions) and prints the metrics under `header` (and `episodes_csv` as
/// print_controller).
void print_policy(const Task& task, const std::string& header, const ObservationPolicy& policy, int episodes,
                  std::uint64_t seed, const std::string& episodes_csv);

}  // namespace kerb::cli
