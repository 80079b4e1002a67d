// The paper's intersection task (Wen et al., Sec. III-B): three vehicles on fixed, pre-assigned paths
// through an unsignalized crossing of two single-carriageway roads, one centralized policy choosing
// the three accelerations. The layout is data (assets/intersections/crossing.toml, described in
// assets/intersections/README.md); the motion is longitudinal along each path.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"
#include "kerb/sim/env.hpp"

namespace kerb::sim {

/// Bad intersection layout data: the message names the file, the line and field, and the reason.
class IntersectionLayoutError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A point of a path and the path's direction there (world frame: x east, y north).
struct PathPose {
  double x_m = 0.0;          ///< east, m
  double y_m = 0.0;          ///< north, m
  double heading_rad = 0.0;  ///< direction of travel, counter-clockwise from east, rad (not wrapped)
  double cos_heading = 1.0;  ///< cos(heading_rad)
  double sin_heading = 0.0;  ///< sin(heading_rad)
};

/// One piece of a path: a straight, or a circular arc (curvature != 0).
struct PathSegment {
  double s0_m = 0.0;           ///< arc length of the path at the segment's start, m
  double length_m = 0.0;       ///< arc length of the segment, m (> 0)
  double curvature_1pm = 0.0;  ///< signed curvature, 1/m: 0 straight, positive turning left
  PathPose start;              ///< pose at the segment's start
};

/// A fixed vehicle path: straights and circular arcs joined tangentially, with the task's two marks.
class IntersectionPath {
 public:
  /// Builds a path from its start pose and segments (s0_m and start poses are filled in here).
  IntersectionPath(std::string name, const PathPose& start, std::vector<PathSegment> segments,
                   double middle_s_m, double exit_s_m);

  /// The path's name (e.g. "west_east").
  const std::string& name() const { return name_; }
  /// Total arc length, m.
  double length_m() const { return length_m_; }
  /// Arc length of the middle point, m (the paper's l is middle_s_m - s).
  double middle_s_m() const { return middle_s_m_; }
  /// Arc length after which a vehicle has passed and no longer takes part, m.
  double exit_s_m() const { return exit_s_m_; }
  /// The segments, in driving order.
  const std::vector<PathSegment>& segments() const { return segments_; }

  /// Pose at arc length s (exact on straights and arcs; beyond either end, along the end's tangent).
  /// Allocation-free, O(number of segments).
  PathPose at(double s_m) const;

 private:
  std::string name_;
  std::vector<PathSegment> segments_;
  double length_m_ = 0.0;
  double middle_s_m_ = 0.0;
  double exit_s_m_ = 0.0;
};

/// A straight road of the layout, for drawing (the task itself uses the paths only).
struct IntersectionRoad {
  std::string name;        ///< e.g. "west_east_road"
  double start_x_m = 0.0;  ///< centre line start, east, m
  double start_y_m = 0.0;  ///< centre line start, north, m
  double end_x_m = 0.0;    ///< centre line end, east, m
  double end_y_m = 0.0;    ///< centre line end, north, m
  int lanes = 2;           ///< lanes across the carriageway (width lanes x lane_width_m)
};

/// A crossing: its roads and the vehicles' fixed paths.
struct IntersectionLayout {
  std::string name;                     ///< layout name
  std::string source;                   ///< file it was loaded from
  double lane_width_m = 3.5;            ///< lane width, m
  std::vector<IntersectionRoad> roads;  ///< roads, for drawing
  std::vector<IntersectionPath> paths;  ///< one per vehicle, in vehicle order
};

/// Loads a layout TOML file (format: assets/intersections/README.md). Throws IntersectionLayoutError
/// naming the file, line, field and reason: missing or unknown key, wrong type, non-positive lane
/// width, a segment of zero or negative length, a path of zero length, a middle point outside the
/// path, an exit not between the middle point and the path's end, a wrong schema version.
IntersectionLayout load_intersection_layout(const std::string& path);

/// A rectangle in the plane: centre, orientation and half sizes (a vehicle's body).
struct OrientedRect {
  double x_m = 0.0;            ///< centre, east, m
  double y_m = 0.0;            ///< centre, north, m
  double cos_heading = 1.0;    ///< cos of the long axis' direction
  double sin_heading = 0.0;    ///< sin of the long axis' direction
  double half_length_m = 0.0;  ///< half extent along the heading, m
  double half_width_m = 0.0;   ///< half extent across it, m
};

/// True when the rectangles overlap or touch (separating-axis test on the four edge normals; a
/// separating gap must be strictly positive).
bool rectangles_overlap(const OrientedRect& a, const OrientedRect& b);

/// Where two paths conflict: the arc-length intervals within which the bodies can overlap (the
/// bounding box, in (s_a, s_b), of every overlapping pair of positions).
struct ConflictZone {
  std::size_t path_a = 0;    ///< index of the first path
  std::size_t path_b = 0;    ///< index of the second path (path_a < path_b)
  bool exists = false;       ///< false: the paths never come close enough to touch
  double a_enter_s_m = 0.0;  ///< first arc length of path_a inside the zone, m
  double a_leave_s_m = 0.0;  ///< last arc length of path_a inside the zone, m
  double b_enter_s_m = 0.0;  ///< first arc length of path_b inside the zone, m
  double b_leave_s_m = 0.0;  ///< last arc length of path_b inside the zone, m
};

/// Conflict zones of every pair of paths (up to their exits) for vehicles of the given size, by a
/// scan of positions every resolution_m, each interval then widened by resolution_m (conservative).
std::vector<ConflictZone> find_conflict_zones(const IntersectionLayout& layout, double vehicle_length_m,
                                              double vehicle_width_m, double resolution_m = 0.1);

/// Settings of the intersection task (config section [env]); defaults are the preset's
/// (assets/intersections/env_section.toml says which the paper states).
struct IntersectionConfig {
  double control_period_s = 0.1;  ///< time per step, s (paper: unstated; the lab's usual 0.1 s)
  int max_episode_steps = 150;  ///< time limit, control periods (15 s; the default starts all pass by 10.1 s)
  int action_repeat = 1;        ///< control periods per policy decision: step() holds its action this long
  double speed_min_mps = 6.0;   ///< speeds are clamped to [speed_min, speed_max] (paper: [6, 14] m/s)
  double speed_max_mps = 14.0;  ///< upper speed bound, m/s
  double accel_limit_mps2 = 3.0;       ///< actions are clipped to +-this (paper: [-3, 3] m/s^2)
  double start_distance_min_m = 20.0;  ///< start l (before the middle point) uniform in [min, max], m
  double start_distance_max_m = 50.0;  ///< upper end of the start distance, m
  double start_speed_min_mps = 6.0;    ///< start speed uniform in [min, max], m/s
  double start_speed_max_mps = 14.0;   ///< upper end of the start speed, m/s
  double vehicle_length_m = 4.8;       ///< body length (rectangle centred on the path point), m
  double vehicle_width_m = 1.8;        ///< body width, m
  double reward_per_pass = 10.0;       ///< reward for each vehicle passing its exit (paper: 10)
  double reward_per_step = -1.0;       ///< reward of every step (paper: -1)
  double reward_success = 10.0;        ///< extra reward when all vehicles have passed (paper: 10)
  double collision_risk = 50.0;        ///< risk of a collision step (paper: 50)
  int collision_checks_per_step = 4;   ///< bodies are tested at this many equally spaced times per step
  double near_miss_margin_m = 0.0;     ///< a near miss: bodies grown by this on every side overlap, m (0: none)
  double near_miss_risk = 0.0;         ///< risk of each step that ends in a near miss without a collision
  double observation_distance_scale_m = 50.0;  ///< observation l_i / this
  double observation_speed_offset_mps = 10.0;  ///< observation (v_i - offset) / scale
  double observation_speed_scale_mps = 4.0;    ///< see observation_speed_offset_mps
  /// > 0: the observation also holds each conflict zone's two gaps at constant speeds, in units of this
  /// many seconds (see IntersectionEnv); 0: positions and speeds only (the paper's observation)
  double observation_conflict_gap_scale_s = 0.0;
};

/// The intersection's env.* keys: their bounds, units and doc lines.
const KeyTable<IntersectionConfig>& intersection_keys();

/// Throws ConfigError naming the field (env.<key>) that is out of range.
void validate(const IntersectionConfig& config);

/// Where the intersection's layout comes from.
struct LayoutSource {
  std::string path = assets_dir() + "/intersections/crossing.toml";  ///< the layout TOML (env.layout)
};

/// The layout's key (env.layout).
const KeyTable<LayoutSource>& layout_keys();

/// Everything needed to build intersection environments, loaded from a config.
struct IntersectionSetup {
  std::shared_ptr<const IntersectionLayout> layout;  ///< the crossing
  IntersectionConfig env;                            ///< the task's settings
};

/// Reads the [env] keys (env.layout, a path relative to the file that sets it; env.control_period_s,
/// ...; assets/intersections/env_section.toml lists every key) and loads the layout. Throws
/// ConfigError or IntersectionLayoutError.
IntersectionSetup load_intersection(Config& config);

/// Number of vehicles of the task.
inline constexpr std::size_t kIntersectionVehicles = 3;
/// Largest observation: positions and speeds, and two gaps for each of the three pairs' conflict zones.
inline constexpr std::size_t kIntersectionMaxObservation = 2 * kIntersectionVehicles + 2 * 3;

/// The vehicles' raw state.
struct IntersectionState {
  std::array<double, kIntersectionVehicles> s_m{};        ///< arc length along each path, m
  std::array<double, kIntersectionVehicles> speed_mps{};  ///< speed, m/s
  std::array<bool, kIntersectionVehicles> passed{};       ///< past its exit (then frozen there)
};

/// Task-specific facts about the last step, for logging, evaluation and rendering.
struct IntersectionInfo {
  std::array<double, kIntersectionVehicles> accel_mps2{};  ///< applied (clipped) accelerations, m/s^2
  int passed_this_step = 0;  ///< vehicles that passed their exit in the last step (all its control periods)
  int vehicles_passed = 0;   ///< vehicles passed so far in this episode
  bool collision = false;    ///< two bodies touched in this step (the episode ends)
  bool success = false;      ///< the last vehicle passed in this step (the episode ends)
  int collided_a = -1;       ///< the first colliding vehicle (lowest index), or -1
  int collided_b = -1;       ///< the second colliding vehicle, or -1
  int near_miss_periods = 0; ///< control periods of the last step that ended in a near miss (see near_miss_margin_m)
  int episode_step = 0;      ///< control periods taken in this episode (action_repeat per step)
};

/// The intersection environment. Observation {l_1, v_1, l_2, v_2, l_3, v_3} scaled as
/// l_i / observation_distance_scale_m and (v_i - observation_speed_offset_mps) /
/// observation_speed_scale_mps, where l_i = middle_s - s_i is the signed distance along path i to its
/// middle point (positive before it, negative after). With observation_conflict_gap_scale_s > 0 it
/// continues, for each conflict zone of vehicles a < b, with the two gaps {t_b,enter - t_a,leave,
/// t_a,enter - t_b,leave} / observation_conflict_gap_scale_s, where t_enter and t_leave are the times to
/// reach the zone's first and last arc length at the vehicle's current speed (0 once reached): a gap
/// >= 0 means that order clears the zone at constant speeds. Action {a_1, a_2, a_3}, m/s^2, clipped to
/// +-accel_limit_mps2. Reward reward_per_step + reward_per_pass per vehicle passing its exit in the step
/// + reward_success when the last one passes; risk {collision_risk on a collision step, else 0}, plus
/// near_miss_risk for each control period that ends with two bodies, grown by near_miss_margin_m on
/// every side, overlapping while the bodies themselves do not (off by default).
/// Terminated on a collision or success, truncated at max_episode_steps.
///
/// One step is one policy decision: the action is held for action_repeat control periods (1: every
/// control period is a decision), the rewards of those periods add up, and the step ends early with the
/// episode; the time limit counts control periods.
///
/// Motion: v' = a exactly over the control period with the speed clamped to [speed_min, speed_max] (a
/// car slows but never stops). A vehicle past its exit is frozen at the exit (its observation is then
/// constant) and takes no part in collisions; its action is ignored. Bodies are tested for overlap
/// at collision_checks_per_step equally spaced times of each step; on a collision the state is the
/// one at that time.
class IntersectionEnv final : public Env {
 public:
  /// Builds the environment on a shared layout; throws ConfigError on invalid parameters or a layout
  /// without exactly three paths.
  IntersectionEnv(std::shared_ptr<const IntersectionLayout> layout, const IntersectionConfig& config);
  /// Builds it from a loaded setup.
  explicit IntersectionEnv(const IntersectionSetup& setup) : IntersectionEnv(setup.layout, setup.env) {}

  const EnvSpec& spec() const override { return spec_; }
  /// Random start from the seed: l_i and v_i uniform in the start ranges, drawn again until no two
  /// bodies overlap (after 1000 tries, every vehicle at start_distance_max_m).
  void reset(std::uint64_t seed, std::span<double> observation) override;
  StepResult step(std::span<const double> action, std::span<double> observation,
                  std::span<double> risk) override;
  /// {collision: 1 on a collision step, success: 1 on the success step, vehicles passed so far}.
  void task_metrics(std::span<double> values) const override;

  /// Starts an episode at distances l_i before the middle points [m] and speeds [m/s] (for tests and
  /// scripted evaluations). Throws std::invalid_argument on a non-finite value, a position off the path
  /// or already past the exit, a speed outside [speed_min, speed_max], overlapping bodies, or an
  /// observation buffer of the wrong size (empty: none written).
  void reset_to(const std::array<double, kIntersectionVehicles>& distance_to_middle_m,
                const std::array<double, kIntersectionVehicles>& speed_mps, std::span<double> observation);

  /// The raw state.
  const IntersectionState& state() const { return state_; }
  /// Facts about the last step (or the reset).
  const IntersectionInfo& info() const { return info_; }
  /// Signed distance of vehicle i to its path's middle point, m (positive before it).
  double distance_to_middle_m(std::size_t i) const { return layout_->paths[i].middle_s_m() - state_.s_m[i]; }
  /// Vehicle i's pose on its path.
  PathPose pose(std::size_t i) const { return layout_->paths[i].at(state_.s_m[i]); }
  /// Vehicle i's body.
  OrientedRect body(std::size_t i) const;
  /// The layout.
  const IntersectionLayout& layout() const { return *layout_; }
  /// The settings.
  const IntersectionConfig& config() const { return config_; }

 private:
  // One control period with `action` (already checked): updates state_ and info_, returns its reward.
  double control_period(std::span<const double> action);
  void observe(std::span<double> observation) const;
  bool bodies_overlap(const std::array<double, kIntersectionVehicles>& s_m,
                      const std::array<bool, kIntersectionVehicles>& present, int& a, int& b,
                      double margin_m = 0.0) const;

  std::shared_ptr<const IntersectionLayout> layout_;
  IntersectionConfig config_;
  std::vector<ConflictZone> gap_zones_;  // the zones whose gaps are observed (none unless configured)
  std::size_t observation_dim_ = 0;
  EnvSpec spec_;
  IntersectionState state_;
  IntersectionInfo info_;
};

/// Distance covered in time t_s from speed v0_mps at constant acceleration a_mps2 with the speed
/// clamped to [v_min, v_max] (exact); writes the end speed to v_end_mps.
double clamped_advance_m(double v0_mps, double a_mps2, double t_s, double v_min_mps, double v_max_mps,
                         double& v_end_mps);

/// Time to cover distance_m (<= 0: 0) from v0_mps at constant acceleration a_mps2 with the speed clamped
/// to [v_min, v_max], s (the inverse of clamped_advance_m).
double clamped_time_to_cover_s(double distance_m, double v0_mps, double a_mps2, double v_min_mps,
                               double v_max_mps);

/// Settings of the rule-based baseline (config section [controller]).
struct IntersectionBaselineParams {
  double time_gap_s = 0.3;       ///< required gap between two vehicles' occupations of a conflict zone, s
  double accel_step_mps2 = 0.5;  ///< resolution of the candidate accelerations, m/s^2
};

/// The planner's controller.* keys.
const KeyTable<IntersectionBaselineParams>& intersection_baseline_keys();

/// Reads [controller] keys (controller.time_gap_s, controller.accel_step_mps2).
IntersectionBaselineParams load_intersection_baseline(Config& config);

/// The rule-based reference: a reservation planner re-run every step. Each vehicle is planned at a
/// constant acceleration (speed-clamped) held to its exit; for each of the 3! priority orders, vehicles
/// in order take the fastest candidate acceleration whose occupation of every conflict zone keeps
/// time_gap_s from those of the vehicles already planned (either side); the order with the earliest
/// total exit time among the conflict-free ones is applied (none conflict-free: the one with the
/// largest smallest gap). Passed vehicles get 0.
class IntersectionBaseline {
 public:
  /// Precomputes the conflict zones of the setup's layout and vehicle size.
  explicit IntersectionBaseline(const IntersectionSetup& setup,
                                const IntersectionBaselineParams& params = {});
  /// Accelerations for a raw state, m/s^2 (within +-accel_limit_mps2). Allocation-free.
  std::array<double, kIntersectionVehicles> accelerations(const IntersectionState& state) const;
  /// The conflict zones it plans with.
  const std::vector<ConflictZone>& zones() const { return zones_; }

 private:
  IntersectionConfig config_;
  IntersectionBaselineParams params_;
  std::array<double, kIntersectionVehicles> exit_s_m_{};
  std::vector<ConflictZone> zones_;
  std::vector<double> candidates_;  // accelerations, fastest first
};

/// A centralized intersection policy: the three accelerations [m/s^2] from the (scaled) observation
/// and the raw state.
using IntersectionPolicy = std::function<std::array<double, kIntersectionVehicles>(
    std::span<const double> observation, const IntersectionState& state)>;

}  // namespace kerb::sim
