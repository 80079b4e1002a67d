// Lane keeping and the intersection crossing as CLI tasks (see tasks.hpp).
#include "tasks.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <limits>
#include <vector>

#include "commands.hpp"
#include "keys.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/intersection_optimum.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "kerb/sim/vehicle.hpp"

namespace kerb::cli {
namespace {

class LaneKeepingTask final : public Task {
 public:
  explicit LaneKeepingTask(sim::Config& config)
      : setup_(sim::load_lane_keeping(config)), baseline_(sim::load_lane_keeping_baseline(config)) {}

  const std::string& name() const override { return name_; }

  std::unique_ptr<sim::Env> make_env(std::size_t index, std::size_t count) const override {
    sim::LaneKeepingConfig c = setup_.env;
    if (index < count) {  // learner i starts on its own stretch of the loop; evaluation anywhere
      c.start_stretch_count = static_cast<int>(count);
      c.start_stretch_index = static_cast<int>(index);
    }
    return std::make_unique<sim::LaneKeepingEnv>(setup_.road, setup_.vehicle, c);
  }

  void print_controller(const std::string& controller, int episodes, std::uint64_t seed,
                        const std::string& episodes_csv) const override {
    if (controller != "baseline")
      throw sim::ConfigError("--controller " + controller + ": lane keeping has only the baseline");
    refuse_episodes_csv(episodes_csv);
    const auto policy = [&](double d, double e) { return baseline_.steer_rad(d, e); };
    const sim::LaneKeepingEvaluation ev = sim::evaluate_lane_keeping(setup_, policy, episodes, seed);
    const auto& env = setup_.env;
    fmt::print(
        "kerb eval: task {} | controller baseline (steer = clip(-({:g} d + {:g} e), +-{:g} rad)) | {} "
        "episodes, seed {}\n",
        name_, baseline_.lateral_gain_rad_per_m, baseline_.heading_gain, baseline_.max_steer_rad, episodes,
        seed);
    fmt::print(
        "  road {:.1f} m loop, lane {:.1f} m, {:.0f} km/h, {} steps of {:g} s per episode, on departure: "
        "{}\n",
        setup_.road->length_m(), setup_.road->lane_width_m(), env.speed_kmh, env.max_episode_steps,
        env.control_period_s, env.after_departure == sim::AfterDeparture::kRecover ? "recover" : "terminate");
    print(ev);
  }

  void expert_action(const sim::Env&, std::span<const double> observation,
                     std::span<double> action) const override {
    action[0] = baseline_.steer_rad(observation[0], observation[1]);  // observation {d, e}
  }

  PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes,
                            std::uint64_t seed) const override {
    const sim::LaneKeepingEvaluation ev =
        sim::evaluate_lane_keeping(setup_, steer_of(&policy), episodes, seed);
    return {ev.episodes, ev.mean_return, ev.std_return,
            ev.episodes > 0 ? static_cast<double>(ev.departures) / ev.episodes : 0.0,
            std::numeric_limits<double>::quiet_NaN()};
  }

  void print_policy(const std::string& header, const ObservationPolicy& policy, int episodes,
                    std::uint64_t seed, const std::string& episodes_csv) const override {
    refuse_episodes_csv(episodes_csv);
    const sim::LaneKeepingEvaluation ev =
        sim::evaluate_lane_keeping(setup_, steer_of(&policy), episodes, seed);
    fmt::print("{} | {} episodes, seed {}\n", header, episodes, seed);
    print(ev);
  }

  render::RenderSummary render(const ObservationPolicy* policy, int episodes, std::uint64_t seed,
                               const render::VideoSettings& settings, const std::string& path,
                               const std::string& still_png) const override {
    return render::render_lane_keeping(setup_, steer_of(policy), episodes, seed, settings, path, still_png);
  }

  render::RenderSummary render_learners(const ObservationPolicy& policy, int learners, std::uint64_t seed,
                                        const render::VideoSettings& settings,
                                        const std::string& path) const override {
    return render::render_lane_keeping_learners(setup_, steer_of(&policy), learners, seed, settings, path);
  }

 private:
  static void refuse_episodes_csv(const std::string& episodes_csv) {
    if (!episodes_csv.empty())
      throw sim::ConfigError("--episodes-csv " + episodes_csv +
                             ": only the intersection writes per-episode rows");
  }

  void print(const sim::LaneKeepingEvaluation& ev) const {
    fmt::print("  mean return           {:10.3f}  (std {:.3f})\n", ev.mean_return, ev.std_return);
    fmt::print("  mean |d|              {:10.4f} m  (max {:.4f} m)\n", ev.mean_abs_lateral_m,
               ev.max_abs_lateral_m);
    fmt::print("  mean |heading error|  {:10.4f} rad\n", ev.mean_abs_heading_error_rad);
    fmt::print("  lane departures       {:10d}  (risk per episode {:.2f})\n", ev.departures,
               ev.mean_risk_per_episode);
    fmt::print("  beyond linear tyres   {:10.4f} of steps (|a_y| > {:.2f} g; max |a_y| {:.2f} m/s^2)\n",
               ev.beyond_linear_tyres_fraction, setup_.env.linear_tyre_limit_mps2 / sim::kGravity_mps2,
               ev.max_abs_lateral_accel_mps2);
  }

  // The steer of `policy` (nullptr: the baseline controller) from the observation {d, e}.
  sim::LaneKeepingPolicy steer_of(const ObservationPolicy* policy) const {
    if (!policy) return [b = baseline_](double d, double e) { return b.steer_rad(d, e); };
    return [policy](double d, double e) {
      const std::array<double, 2> observation{d, e};
      std::array<double, 1> action{};
      (*policy)(observation, action);
      return action[0];
    };
  }

  std::string name_ = "lane_keeping";
  sim::LaneKeepingSetup setup_;
  sim::LaneKeepingBaseline baseline_;
};

class IntersectionTask final : public Task {
 public:
  explicit IntersectionTask(sim::Config& config)
      : setup_(sim::load_intersection(config)),
        baseline_params_(sim::load_intersection_baseline(config)),
        baseline_(setup_, baseline_params_) {}

  const std::string& name() const override { return name_; }

  std::unique_ptr<sim::Env> make_env(std::size_t, std::size_t) const override {
    return std::make_unique<sim::IntersectionEnv>(setup_);
  }

  void print_controller(const std::string& controller, int episodes, std::uint64_t seed,
                        const std::string& episodes_csv) const override {
    if (controller == "optimum") {
      print_optimum(episodes, seed, episodes_csv);
      return;
    }
    if (controller != "baseline")
      throw sim::ConfigError("--controller " + controller + ": the intersection has baseline and optimum");
    const auto policy = [&](std::span<const double>, const sim::IntersectionState& state) {
      return baseline_.accelerations(state);
    };
    fmt::print(
        "kerb eval: task {} | controller baseline (reservation of the conflict zones, time gap {:g} s) | {} "
        "episodes, seed {}\n",
        name_, baseline_params_.time_gap_s, episodes, seed);
    print(sim::evaluate_intersection(setup_, policy, episodes, seed), episodes_csv);
  }

  void expert_action(const sim::Env& env, std::span<const double>, std::span<double> action) const override {
    const auto& crossing = dynamic_cast<const sim::IntersectionEnv&>(env);
    const std::array<double, sim::kIntersectionVehicles> a = baseline_.accelerations(crossing.state());
    std::copy(a.begin(), a.end(), action.begin());
  }

  PolicyEvaluation evaluate(const ObservationPolicy& policy, int episodes,
                            std::uint64_t seed) const override {
    const sim::IntersectionEvaluation ev =
        sim::evaluate_intersection(setup_, accelerate_of(policy), episodes, seed);
    const double n = std::max(ev.episodes, 1);
    return {ev.episodes, ev.mean_return, ev.std_return, static_cast<double>(ev.collisions) / n,
            static_cast<double>(ev.successes) / n};
  }

  void print_policy(const std::string& header, const ObservationPolicy& policy, int episodes,
                    std::uint64_t seed, const std::string& episodes_csv) const override {
    fmt::print("{} | {} episodes, seed {}\n", header, episodes, seed);
    print(sim::evaluate_intersection(setup_, accelerate_of(policy), episodes, seed), episodes_csv);
  }

  render::RenderSummary render(const ObservationPolicy* policy, int episodes, std::uint64_t seed,
                               const render::VideoSettings& settings, const std::string& path,
                               const std::string& still_png) const override {
    sim::IntersectionPolicy drive = [this](std::span<const double>, const sim::IntersectionState& state) {
      return baseline_.accelerations(state);
    };
    if (policy) drive = accelerate_of(*policy);
    return render::render_intersection(setup_, drive, episodes, seed, settings, path, still_png);
  }

  render::RenderSummary render_learners(const ObservationPolicy& policy, int learners, std::uint64_t seed,
                                        const render::VideoSettings& settings,
                                        const std::string& path) const override {
    return render::render_intersection_learners(setup_, accelerate_of(policy), learners, seed, settings,
                                                path);
  }

 private:
  // The best collision-free plan of every start (sim/include/kerb/sim/intersection_optimum.hpp): a
  // search over brake-then-full-throttle plans through the real environment.
  void print_optimum(int episodes, std::uint64_t seed, const std::string& episodes_csv) const {
    const sim::IntersectionOptimumSummary o = sim::estimate_intersection_optimum(setup_, episodes, seed);
    if (!episodes_csv.empty()) {
      std::string csv =
          "episode,collision_free,best_return,best_steps,brake_steps_1,brake_steps_2,brake_steps_3\n";
      for (std::size_t k = 0; k < o.per_start.size(); ++k) {
        const sim::IntersectionOptimum& p = o.per_start[k];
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
        name_, episodes, seed);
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

  void print(const sim::IntersectionEvaluation& ev, const std::string& episodes_csv) const {
    if (!episodes_csv.empty()) {
      // One row per episode: its start (l in m, v in m/s) and how it ended (vehicles 1-based, 0: none).
      std::string csv =
          "episode,l_1_m,v_1_mps,l_2_m,v_2_mps,l_3_m,v_3_mps,return,steps,vehicles_passed,collision,"
          "collided_a,collided_b\n";
      for (std::size_t k = 0; k < ev.per_episode.size(); ++k) {
        const sim::IntersectionEpisode& e = ev.per_episode[k];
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
               ev.mean_episode_steps, setup_.env.control_period_s, ev.mean_vehicles_passed);
    if (setup_.env.action_repeat > 1)
      fmt::print("  decisions             every {} steps (env.action_repeat: each action held {:g} s)\n",
                 setup_.env.action_repeat, setup_.env.action_repeat * setup_.env.control_period_s);
  }

  static sim::IntersectionPolicy accelerate_of(const ObservationPolicy& policy) {
    return [&policy](std::span<const double> observation, const sim::IntersectionState&) {
      std::array<double, sim::kIntersectionVehicles> action{};
      policy(observation, action);
      return action;
    };
  }

  std::string name_ = "intersection";
  sim::IntersectionSetup setup_;
  sim::IntersectionBaselineParams baseline_params_;
  sim::IntersectionBaseline baseline_;
};

}  // namespace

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
      sim::Config preset = sim::Config::load(sim::assets_dir() + "/presets/" + name + ".toml");
      if (preset.get_string("task", PresetHeader{}.task) == task) names.push_back(name);
    } catch (const sim::ConfigError&) {
      names.push_back(name);  // offered, so that the verb that loads it says what is wrong with it
    }
  }
  return names;
}

const std::vector<std::string>& task_names() {
  static const std::vector<std::string> names{"lane_keeping", "intersection"};
  return names;
}

std::unique_ptr<Task> load_task(sim::Config& config) {
  PresetHeader header;
  task_keys().read(config, header);
  const std::string& task = header.task;
  if (task == "intersection") return std::make_unique<IntersectionTask>(config);
  return std::make_unique<LaneKeepingTask>(config);
}

}  // namespace kerb::cli
