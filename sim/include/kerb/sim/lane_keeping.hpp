// The paper's lane-keeping task (Wen et al., Sec. III-A): keep a car at 50 km/h on the centre of a
// closed-loop 3 m road by steering the front wheels, on the 2-DOF dynamic bicycle model.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <numbers>
#include <string>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/bullet_vehicle.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/road.hpp"
#include "kerb/sim/vehicle.hpp"

namespace kerb::sim {

/// What counts as leaving the lane.
enum class DepartureRule {
  kCentre,  ///< the car's centre leaves the lane, |d| > lane_width / 2 (the paper's |d| > 1.5 m)
  kBody,    ///< the body's corners leave the lane (stricter; approximate: a rectangle centred on the CG,
            ///< the road straight over the car's length)
};

/// What happens after a lane departure.
enum class AfterDeparture {
  kRecover,    ///< the car is put back on the centre line at the same arc length and the episode goes on
  kTerminate,  ///< the episode ends (terminated: no bootstrap)
};

/// Which vehicle model drives the car.
enum class Dynamics {
  kBicycle,  ///< the 2-DOF dynamic bicycle model with linear tyres (the paper's)
  kBullet,   ///< the Bullet physics world (suspension, load transfer, slip or stock tyres)
};

/// Settings of the lane-keeping task (config section [env]); defaults are the paper preset's.
struct LaneKeepingConfig {
  double speed_kmh = 50.0;                          ///< constant longitudinal speed (paper: 50 km/h)
  double control_period_s = 0.1;                    ///< time per step, s (paper: unstated; 0.1 s)
  int max_episode_steps = 200;                      ///< time limit, steps (20 s at 0.1 s; ~278 m)
  double steer_limit_rad = std::numbers::pi / 4.0;  ///< actions are clipped to +-this (paper: pi/4)
  double start_lateral_max_m = 0.3;                 ///< start offset d uniform in +-this, m
  double start_heading_max_rad = 0.05;              ///< start heading error uniform in +-this, rad
  double lateral_weight = 100.0 / 9.0;              ///< reward = -lateral_weight d^2 - heading_weight e^2
  double heading_weight = 1.0;                      ///< (paper: 100/9 and 1)
  double departure_risk = 100.0;                    ///< risk of a lane departure (paper: 100)
  DepartureRule departure_rule = DepartureRule::kCentre;
  AfterDeparture after_departure = AfterDeparture::kRecover;
  double linear_tyre_limit_mps2 = 0.4 * kGravity_mps2;  ///< |a_y| above this is outside the linear-tyre range
  double validity_risk = 0.0;  ///< > 0: a second risk, "lateral_acceleration", of this per step whose peak |a_y|
                               ///< exceeds linear_tyre_limit_mps2 (where the bicycle model stops being valid)
  bool steady_cornering_start = true;  ///< starts/recoveries corner steadily with the road (else r = v_y = 0)
  int start_stretch_index = 0;         ///< starts are drawn from stretch `index` of `count`
  int start_stretch_count = 1;         ///< equal stretches of the loop (learner i: its own)
  Dynamics dynamics = Dynamics::kBicycle;  ///< vehicle model (env.dynamics)
  BulletOptions bullet;                    ///< the Bullet world's settings, when dynamics is kBullet
};

/// The lane-keeping task's env.* keys (the road's and Bullet's aside): bounds, units, doc lines.
const KeyTable<LaneKeepingConfig>& lane_keeping_keys();

/// Throws ConfigError naming the field that is out of range.
void validate(const LaneKeepingConfig& config);

/// Where the lane-keeping road comes from: its survey file and how it is loaded.
struct RoadSource {
  std::string path = assets_dir() + "/roads/test_field.csv";  ///< the survey CSV (env.road)
  RoadOptions options;                                         ///< lane width and sample spacing
};

/// The road's keys (env.road, env.lane_width_m, env.road_sample_spacing_m).
const KeyTable<RoadSource>& road_keys();

/// Throws ConfigError (naming env.start_lateral_max_m) when the widest random start would already
/// be a departure on a lane of `lane_width_m`.
void check_start_inside_lane(const LaneKeepingConfig& config, const VehicleParams& vehicle,
                             double lane_width_m);

/// Everything needed to build lane-keeping environments, loaded from a config.
struct LaneKeepingSetup {
  std::shared_ptr<const Road> road;
  VehicleParams vehicle;
  LaneKeepingConfig env;
};

/// Reads the Bullet world's keys (env.bullet_tyres, env.physics_hz and the [vehicle] keys
/// friction_coefficient, ride_frequency_hz, damping_ratio, suspension_travel_m, roll_centre_height_m,
/// roll_inertia_kgm2, pitch_inertia_kgm2) for steps of `control_period_s`. Throws ConfigError.
BulletOptions load_bullet_options(Config& config, double control_period_s);

/// Reads [env] and [vehicle] keys (env.road, env.lane_width_m, env.speed_kmh, ...; see the preset
/// assets/presets/lane_keeping.toml for every key) and loads the road. Throws ConfigError/RoadError.
LaneKeepingSetup load_lane_keeping(Config& config);

/// Task-specific facts about the last step, for logging, evaluation and rendering.
struct LaneKeepingInfo {
  RoadProjection projection;         ///< where the car is on the road (before any recovery)
  double lateral_m = 0.0;            ///< d, m
  double heading_error_rad = 0.0;    ///< car yaw minus road heading, wrapped, rad
  double steer_rad = 0.0;            ///< applied (clipped) front-wheel angle, rad
  double lateral_accel_mps2 = 0.0;   ///< the step's peak a_y, m/s^2
  double speed_mps = 0.0;            ///< forward speed at the end of the step, m/s (constant for the bicycle)
  bool departed = false;             ///< the car left the lane in this step
  bool beyond_linear_tyres = false;  ///< |a_y| exceeded the linear-tyre limit in this step
  int episode_step = 0;              ///< steps taken in this episode
  double distance_m = 0.0;           ///< arc length driven along the road this episode, m
};

/// The lane-keeping environment. Observation {d [m], heading error [rad]}; action {front-wheel
/// angle [rad]}; reward -(100/9) d^2 - e^2; risk {100 on a lane departure, else 0}, and with
/// validity_risk > 0 a second entry {validity_risk when the step's peak |a_y| is beyond the
/// linear-tyre limit, else 0}. The car is
/// the bicycle model or, with `dynamics = kBullet`, a Bullet physics car (same interface; starts and
/// recoveries place the Bullet car at the state the bicycle model would start from).
class LaneKeepingEnv final : public Env {
 public:
  /// Builds the environment on a shared road; throws ConfigError on invalid parameters.
  LaneKeepingEnv(std::shared_ptr<const Road> road, const VehicleParams& vehicle,
                 const LaneKeepingConfig& config);
  /// Builds it from a loaded setup.
  explicit LaneKeepingEnv(const LaneKeepingSetup& setup)
      : LaneKeepingEnv(setup.road, setup.vehicle, setup.env) {}

  const EnvSpec& spec() const override { return spec_; }
  void reset(std::uint64_t seed, std::span<double> observation) override;
  StepResult step(std::span<const double> action, std::span<double> observation,
                  std::span<double> risk) override;

  /// {|d| [m], 1 if the step's peak |a_y| exceeded the linear-tyre limit else 0}.
  void task_metrics(std::span<double> values) const override;
  /// The task metrics' names (EnvSpec::metric_names), in task_metrics()'s order.
  static constexpr const char* kAbsLateralMetric = "abs_lateral_m";
  static constexpr const char* kBeyondLinearTyresMetric = "beyond_linear_tyres";  ///< see kAbsLateralMetric

  /// Puts the car at arc length s with offset d and heading error e, cornering steadily with the
  /// road's curvature there (zero lateral velocity and yaw rate on a straight), and starts a new
  /// episode (for tests and scripted evaluations). Throws std::invalid_argument on a non-finite
  /// start or an observation buffer of the wrong size.
  void reset_to(double s_m, double lateral_m, double heading_error_rad, std::span<double> observation);

  /// The vehicle's planar state.
  const BicycleState& state() const { return state_; }
  /// The Bullet car, or nullptr with the bicycle model (for drawing and diagnostics).
  const BulletVehicle* bullet() const { return bullet_.get(); }
  /// Facts about the last step (or the reset).
  const LaneKeepingInfo& info() const { return info_; }
  /// The road.
  const Road& road() const { return *road_; }
  /// The settings.
  const LaneKeepingConfig& config() const { return config_; }
  /// The vehicle parameters.
  const VehicleParams& vehicle() const { return vehicle_; }

 private:
  void settle_on_curve(double curvature_1pm);  // steady-cornering lateral states for a curvature
  void locate(std::size_t hint);               // projects the car onto the road near sample `hint` into info_
  void observe(std::span<double> observation);
  void predict_next_hint();  // where the next step's projection starts (prefetches it)
  bool outside_lane() const;

  std::shared_ptr<const Road> road_;
  VehicleParams vehicle_;
  LaneKeepingConfig config_;
  BicycleModel model_;                     // also the start states' steady cornering
  std::unique_ptr<BulletVehicle> bullet_;  // the physics car, when dynamics is kBullet
  EnvSpec spec_;
  BicycleState state_;
  LaneKeepingInfo info_;
  std::size_t next_hint_ = 0;   // road sample where the next projection starts
  double inv_spacing_m_ = 0.0;  // 1 / road sample spacing, 1/m
};

/// The classical reference: linear state feedback on the observation,
/// delta = clip(-(lateral_gain d + heading_gain e), +-max_steer), then clipped by the environment.
struct LaneKeepingBaseline {
  double lateral_gain_rad_per_m = 0.4;  ///< steer per metre of offset, rad/m
  double heading_gain = 3.0;            ///< steer per radian of heading error, rad/rad
  double max_steer_rad = 0.06;  ///< its own steer limit, rad (0.06 rad: 0.4 g in steady cornering at 50 km/h)
  /// Front-wheel angle for an observation {d, e}, rad.
  double steer_rad(double lateral_m, double heading_error_rad) const {
    const double steer = -(lateral_gain_rad_per_m * lateral_m + heading_gain * heading_error_rad);
    return steer > max_steer_rad ? max_steer_rad : (steer < -max_steer_rad ? -max_steer_rad : steer);
  }
};

/// The baseline controller's controller.* keys.
const KeyTable<LaneKeepingBaseline>& lane_keeping_baseline_keys();

/// Reads [controller] keys (controller.lateral_gain_rad_per_m, controller.heading_gain,
/// controller.max_steer_rad).
LaneKeepingBaseline load_lane_keeping_baseline(Config& config);

/// A lane-keeping policy: front-wheel angle [rad] from the observation {d, e}.
using LaneKeepingPolicy = std::function<double(double lateral_m, double heading_error_rad)>;

}  // namespace kerb::sim
