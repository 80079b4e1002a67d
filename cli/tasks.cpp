// kerb eval's reports of the tasks (see tasks.hpp).
#include "tasks.hpp"

#include <fmt/format.h>

#include <stdexcept>
#include <string>

#include "commands.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "kerb/sim/vehicle.hpp"
#include "kerb/studies/intersection_evaluation.hpp"
#include "kerb/studies/intersection_optimum.hpp"
#include "kerb/studies/lane_keeping_evaluation.hpp"

namespace kerb::cli {
namespace {

void refuse_episodes_csv(const std::string& episodes_csv) {
  if (!episodes_csv.empty())
    throw sim::ConfigError("--episodes-csv " + episodes_csv + ": only the intersection writes per-episode rows");
}

void print_lane_keeping(const tasks::LaneKeepingTask& task, const studies::LaneKeepingEvaluation& ev) {
  fmt::print("  mean return           {:10.3f}  (std {:.3f})\n", ev.mean_return, ev.std_return);
  fmt::print("  mean |d|              {:10.4f} m  (max {:.4f} m)\n", ev.mean_abs_lateral_m, ev.max_abs_lateral_m);
  fmt::print("  mean |heading error|  {:10.4f} rad\n", ev.mean_abs_heading_error_rad);
  fmt::print("  lane departures       {:10d}  (risk per episode {:.2f})\n", ev.departures, ev.mean_risk_per_episode);
  fmt::print("  beyond linear tyres   {:10.4f} of steps (|a_y| > {:.2f} g; max |a_y| {:.2f} m/s^2)\n",
             ev.beyond_linear_tyres_fraction, task.setup().env.linear_tyre_limit_mps2 / sim::kGravity_mps2,
             ev.max_abs_lateral_accel_mps2);
}

void print_lane_keeping_controller(const tasks::LaneKeepingTask& task, const std::string& controller, int episodes,
                                   std::uint64_t seed, const std::string& episodes_csv) {
  if (controller != "baseline")
    throw sim::ConfigError("--controller " + controller + ": lane keeping has only the baseline");
  refuse_episodes_csv(episodes_csv);
  const studies::LaneKeepingEvaluation ev =
      studies::evaluate_lane_keeping(task.setup(), task.steer_of(nullptr), episodes, seed);
  const auto& env = task.setup().env;
  const auto& baseline = task.baseline();
  fmt::print(
      "kerb eval: task {} | controller baseline (steer = clip(-({:g} d + {:g} e), +-{:g} rad)) | {} "
      "episodes, seed {}\n",
      task.name(), baseline.lateral_gain_rad_per_m, baseline.heading_gain, baseline.max_steer_rad, episodes, seed);
  fmt::print(
      "  road {:.1f} m loop, lane {:.1f} m, {:.0f} km/h, {} steps of {:g} s per episode, on departure: "
      "{}\n",
      task.setup().road->length_m(), task.setup().road->lane_width_m(), env.speed_kmh, env.max_episode_steps,
      env.control_period_s, env.after_departure == sim::AfterDeparture::kRecover ? "recover" : "terminate");
  print_lane_keeping(task, ev);
}

void print_intersection(const tasks::IntersectionTask& task, const studies::IntersectionEvaluation& ev,
                        const std::string& episodes_csv) {
  if (!episodes_csv.empty()) {
    // One row per episode: its start (l in m, v in m/s) and how it ended (vehicles 1-based, 0: none).
    std::string csv =
        "episode,l_1_m,v_1_mps,l_2_m,v_2_mps,l_3_m,v_3_mps,return,steps,vehicles_passed,collision,"
        "collided_a,collided_b\n";
    for (std::size_t k = 0; k < ev.per_episode.size(); ++k) {
      const studies::IntersectionEpisode& e = ev.per_episode[k];
      csv += fmt::format("{}", k + 1);
      for (std::size_t i = 0; i < sim::kIntersectionVehicles; ++i)
        csv += fmt::format(",{},{}", format_number(e.start_distance_m[i]),
                           format_number(e.start_speed_mps[i]));
      csv += fmt::format(",{},{},{},{},{},{}\n", format_number(e.episode_return), e.control_periods,
                         e.vehicles_passed, e.collision ? 1 : 0, e.collided_a + 1, e.collided_b + 1);
    }
    write_file(episodes_csv, csv);
  }
  fmt::print("  mean return           {:10.3f}  (std {:.3f})\n", ev.mean_return, ev.std_return);
  fmt::print("  collisions            {:10d}  (risk per episode {:.2f})\n", ev.collisions,
             ev.mean_risk_per_episode);
  fmt::print("  successes             {:10d}  (all three vehicles passed)\n", ev.successes);
  fmt::print("  time-outs             {:10d}\n", ev.timeouts);
  fmt::print("  mean episode length   {:10.1f} steps of {:g} s  ({:.2f} vehicles passed per episode)\n",
             ev.mean_episode_steps, task.setup().env.control_period_s, ev.mean_vehicles_passed);
  if (task.setup().env.action_repeat > 1)
    fmt::print("  decisions             every {} steps (env.action_repeat: each action held {:g} s)\n",
               task.setup().env.action_repeat, task.setup().env.action_repeat * task.setup().env.control_period_s);
}

void print_intersection_optimum(const tasks::IntersectionTask& task, int episodes, std::uint64_t seed,
                                const std::string& episodes_csv) {
  const studies::IntersectionOptimumSummary o =
      studies::estimate_intersection_optimum(task.setup(), episodes, seed);
  if (!episodes_csv.empty()) {
    std::string csv =
        "episode,collision_free,best_return,best_steps,brake_steps_1,brake_steps_2,brake_steps_3\n";
    for (std::size_t k = 0; k < o.per_start.size(); ++k) {
      const studies::IntersectionOptimum& p = o.per_start[k];
      csv += fmt::format("{},{},{},{},{},{},{}\n", k + 1, p.collision_free ? 1 : 0,
                         format_number(p.collision_free ? p.best_return : p.best_colliding_return),
                         p.best_steps, p.best_plan[0].brake_steps, p.best_plan[1].brake_steps,
                         p.best_plan[2].brake_steps);
    }
    write_file(episodes_csv, csv);
  }
  fmt::print(
      "kerb eval: task {} | controller optimum (best collision-free plan of each start: brake b_i steps "
      "at -a_max, then full throttle) | {} episodes, seed {}\n",
      task.name(), episodes, seed);
  fmt::print("  mean optimal return   {:10.3f}  (over the {} starts with a collision-free plan)\n",
             o.mean_optimal_return, o.collision_free_starts);
  fmt::print("  mean over all starts  {:10.3f}  (the others at their best colliding return)\n",
             o.mean_return_all);
  fmt::print("  no collision-free plan{:10.4f} of starts (an upper bound on the unavoidable share)\n",
             o.no_collision_free_share);
  fmt::print("  all full throttle     {:10.3f}  (collides in {:.1f}% of starts)\n",
             o.mean_full_throttle_return, 100.0 * o.full_throttle_collision_share);
  fmt::print("  plans simulated       {:10d}  ({:.2f} s{})\n", o.plans_simulated, o.seconds,
             o.cut_starts > 0 ? fmt::format(", {} searches cut at the plan cap", o.cut_starts) : "");
}

void print_intersection_controller(const tasks::IntersectionTask& task, const std::string& controller, int episodes,
                                   std::uint64_t seed, const std::string& episodes_csv) {
  if (controller == "optimum") {
    print_intersection_optimum(task, episodes, seed, episodes_csv);
    return;
  }
  if (controller != "baseline")
    throw sim::ConfigError("--controller " + controller + ": the intersection has baseline and optimum");
  fmt::print(
      "kerb eval: task {} | controller baseline (reservation of the conflict zones, time gap {:g} s) | {} "
      "episodes, seed {}\n",
      task.name(), task.baseline_params().time_gap_s, episodes, seed);
  print_intersection(
      task, studies::evaluate_intersection(task.setup(), task.accelerate_of(nullptr), episodes, seed),
      episodes_csv);
}

}  // namespace

void print_controller(const Task& task, const std::string& controller, int episodes, std::uint64_t seed,
                      const std::string& episodes_csv) {
  if (const auto* lane = dynamic_cast<const tasks::LaneKeepingTask*>(&task))
    return print_lane_keeping_controller(*lane, controller, episodes, seed, episodes_csv);
  if (const auto* crossing = dynamic_cast<const tasks::IntersectionTask*>(&task))
    return print_intersection_controller(*crossing, controller, episodes, seed, episodes_csv);
  throw std::invalid_argument("print_controller: no report for the task " + task.name());
}

void print_policy(const Task& task, const std::string& header, const ObservationPolicy& policy, int episodes,
                  std::uint64_t seed, const std::string& episodes_csv) {
  if (const auto* lane = dynamic_cast<const tasks::LaneKeepingTask*>(&task)) {
    refuse_episodes_csv(episodes_csv);
    fmt::print("{} | {} episodes, seed {}\n", header, episodes, seed);
    print_lane_keeping(
        *lane, studies::evaluate_lane_keeping(lane->setup(), lane->steer_of(&policy), episodes, seed));
    return;
  }
  if (const auto* crossing = dynamic_cast<const tasks::IntersectionTask*>(&task)) {
    fmt::print("{} | {} episodes, seed {}\n", header, episodes, seed);
    print_intersection(
        *crossing,
        studies::evaluate_intersection(crossing->setup(), crossing->accelerate_of(&policy), episodes, seed),
        episodes_csv);
    return;
  }
  throw std::invalid_argument("print_policy: no report for the task " + task.name());
}

}  // namespace kerb::cli
