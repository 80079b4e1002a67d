#include "kerb/sim/lane_keeping.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace kerb::sim {
namespace {

double kmh_to_mps(double kmh) {
  return kmh / 3.6;
}

template <class T>
void require(bool ok, const char* field, T value, const char* reason) {
  if (!ok) throw ConfigError(fmt::format("env.{}: {} (got {})", field, reason, value));
}

}  // namespace

void validate(const LaneKeepingConfig& c) {
  require(std::isfinite(c.speed_kmh) && c.speed_kmh >= 1.0 && c.speed_kmh <= 200.0, "speed_kmh", c.speed_kmh,
          "must be in [1, 200] km/h");
  require(std::isfinite(c.control_period_s) && c.control_period_s >= 1e-3 && c.control_period_s <= 1.0,
          "control_period_s", c.control_period_s, "must be in [0.001, 1] s");
  require(c.max_episode_steps >= 1, "max_episode_steps", c.max_episode_steps, "must be at least 1");
  require(std::isfinite(c.steer_limit_rad) && c.steer_limit_rad > 0.0 && c.steer_limit_rad <= 1.2,
          "steer_limit_rad", c.steer_limit_rad, "must be in (0, 1.2] rad");
  require(std::isfinite(c.start_lateral_max_m) && c.start_lateral_max_m >= 0.0, "start_lateral_max_m",
          c.start_lateral_max_m, "must be >= 0 m");
  require(std::isfinite(c.start_heading_max_rad) && c.start_heading_max_rad >= 0.0 &&
              c.start_heading_max_rad <= 1.0,
          "start_heading_max_rad", c.start_heading_max_rad, "must be in [0, 1] rad");
  require(std::isfinite(c.lateral_weight) && c.lateral_weight >= 0.0, "reward_lateral_weight",
          c.lateral_weight, "must be >= 0");
  require(std::isfinite(c.heading_weight) && c.heading_weight >= 0.0, "reward_heading_weight",
          c.heading_weight, "must be >= 0");
  require(std::isfinite(c.departure_risk) && c.departure_risk >= 0.0, "departure_risk", c.departure_risk,
          "must be >= 0");
  require(std::isfinite(c.linear_tyre_limit_mps2) && c.linear_tyre_limit_mps2 > 0.0, "linear_tyre_limit_g",
          c.linear_tyre_limit_mps2 / kGravity_mps2, "must be > 0");
  require(std::isfinite(c.validity_risk) && c.validity_risk >= 0.0, "validity_risk", c.validity_risk,
          "must be >= 0");
  require(c.start_stretch_count >= 1, "start_stretch_count", c.start_stretch_count, "must be at least 1");
  require(c.start_stretch_index >= 0 && c.start_stretch_index < c.start_stretch_count, "start_stretch_index",
          c.start_stretch_index, "must be in [0, start_stretch_count)");
}

void check_start_inside_lane(const LaneKeepingConfig& c, const VehicleParams& vehicle, double lane_width_m) {
  // The widest start (largest offset and heading error) must not already count as a departure.
  double extent = 0.0;
  if (c.departure_rule == DepartureRule::kBody) {
    extent = 0.5 * vehicle.body_length_m * std::sin(c.start_heading_max_rad) +
             0.5 * vehicle.body_width_m * std::cos(c.start_heading_max_rad);
  }
  if (c.start_lateral_max_m + extent >= 0.5 * lane_width_m) {
    throw ConfigError(fmt::format("env.start_lateral_max_m: {} m starts outside the lane (half width {} m{})",
                                  c.start_lateral_max_m, 0.5 * lane_width_m,
                                  c.departure_rule == DepartureRule::kBody
                                      ? fmt::format(", less {:.2f} m of body under the body rule", extent)
                                      : ""));
  }
}

BulletOptions load_bullet_options(Config& cfg, double control_period_s) {
  constexpr double kBig = 1e9;
  BulletOptions b;
  b.tyres = cfg.get_string("env.bullet_tyres", "slip", {"slip", "stock"}) == "stock" ? TyreModel::kStock
                                                                                     : TyreModel::kSlip;
  b.physics_hz = static_cast<int>(cfg.get_int("env.physics_hz", b.physics_hz, 30, 10000));
  b.friction_coefficient = cfg.get_double("vehicle.friction_coefficient", b.friction_coefficient, 0.05, 3.0);
  b.ride_frequency_hz = cfg.get_double("vehicle.ride_frequency_hz", b.ride_frequency_hz, 0.3, 10.0);
  b.damping_ratio = cfg.get_double("vehicle.damping_ratio", b.damping_ratio, 0.01, 2.0);
  b.suspension_travel_m = cfg.get_double("vehicle.suspension_travel_m", b.suspension_travel_m, 0.01, 1.0);
  b.roll_centre_height_m = cfg.get_double("vehicle.roll_centre_height_m", b.roll_centre_height_m, 0.0, 10.0);
  b.roll_inertia_kgm2 = cfg.get_double("vehicle.roll_inertia_kgm2", b.roll_inertia_kgm2, 1e-3, kBig);
  b.pitch_inertia_kgm2 = cfg.get_double("vehicle.pitch_inertia_kgm2", b.pitch_inertia_kgm2, 1e-3, kBig);
  validate(b);
  physics_steps_per_period(b, control_period_s);
  return b;
}

LaneKeepingSetup load_lane_keeping(Config& cfg) {
  LaneKeepingSetup setup;
  LaneKeepingConfig& e = setup.env;
  e.dynamics = cfg.get_string("env.dynamics", "bicycle", {"bicycle", "bullet"}) == "bullet"
                   ? Dynamics::kBullet
                   : Dynamics::kBicycle;
  e.speed_kmh = cfg.get_double("env.speed_kmh", e.speed_kmh, 1.0, 200.0);
  e.control_period_s = cfg.get_double("env.control_period_s", e.control_period_s, 1e-3, 1.0);
  e.max_episode_steps =
      static_cast<int>(cfg.get_int("env.max_episode_steps", e.max_episode_steps, 1, 100000000));
  e.steer_limit_rad = cfg.get_double("env.steer_limit_rad", e.steer_limit_rad, 1e-3, 1.2);
  e.start_lateral_max_m = cfg.get_double("env.start_lateral_max_m", e.start_lateral_max_m, 0.0, 100.0);
  e.start_heading_max_rad = cfg.get_double("env.start_heading_max_rad", e.start_heading_max_rad, 0.0, 1.0);
  e.lateral_weight = cfg.get_double("env.reward_lateral_weight", e.lateral_weight, 0.0, 1e6);
  e.heading_weight = cfg.get_double("env.reward_heading_weight", e.heading_weight, 0.0, 1e6);
  e.departure_risk = cfg.get_double("env.departure_risk", e.departure_risk, 0.0, 1e6);
  e.departure_rule = cfg.get_string("env.departure_rule", "centre", {"centre", "body"}) == "body"
                         ? DepartureRule::kBody
                         : DepartureRule::kCentre;
  e.after_departure =
      cfg.get_string("env.after_departure", "recover", {"recover", "terminate"}) == "terminate"
          ? AfterDeparture::kTerminate
          : AfterDeparture::kRecover;
  e.linear_tyre_limit_mps2 = kGravity_mps2 * cfg.get_double("env.linear_tyre_limit_g", 0.4, 0.01, 5.0);
  e.validity_risk = cfg.get_double("env.validity_risk", e.validity_risk, 0.0, 1e6);
  e.steady_cornering_start = cfg.get_bool("env.steady_cornering_start", e.steady_cornering_start);
  e.start_stretch_count =
      static_cast<int>(cfg.get_int("env.start_stretch_count", e.start_stretch_count, 1, 1000000));
  e.start_stretch_index = static_cast<int>(
      cfg.get_int("env.start_stretch_index", e.start_stretch_index, 0, e.start_stretch_count - 1));

  VehicleParams& v = setup.vehicle;
  constexpr double kBig = 1e9;
  v.mass_kg = cfg.get_double("vehicle.mass_kg", v.mass_kg, 1.0, kBig);
  v.yaw_inertia_kgm2 = cfg.get_double("vehicle.yaw_inertia_kgm2", v.yaw_inertia_kgm2, 1e-3, kBig);
  v.cg_to_front_axle_m = cfg.get_double("vehicle.cg_to_front_axle_m", v.cg_to_front_axle_m, 0.01, 100.0);
  v.cg_to_rear_axle_m = cfg.get_double("vehicle.cg_to_rear_axle_m", v.cg_to_rear_axle_m, 0.01, 100.0);
  v.front_axle_cornering_stiffness_npr = cfg.get_double("vehicle.front_axle_cornering_stiffness_npr",
                                                        v.front_axle_cornering_stiffness_npr, 1.0, kBig);
  v.rear_axle_cornering_stiffness_npr = cfg.get_double("vehicle.rear_axle_cornering_stiffness_npr",
                                                       v.rear_axle_cornering_stiffness_npr, 1.0, kBig);
  v.track_width_m = cfg.get_double("vehicle.track_width_m", v.track_width_m, 0.1, 100.0);
  v.wheel_radius_m = cfg.get_double("vehicle.wheel_radius_m", v.wheel_radius_m, 0.01, 10.0);
  v.cg_height_m = cfg.get_double("vehicle.cg_height_m", v.cg_height_m, 0.01, 10.0);
  v.body_length_m = cfg.get_double("vehicle.body_length_m", v.body_length_m, 0.1, 100.0);
  v.body_width_m = cfg.get_double("vehicle.body_width_m", v.body_width_m, 0.1, 100.0);
  validate(v);
  // Read only for Bullet: set for the bicycle, they stay unread, and unread keys are errors.
  if (e.dynamics == Dynamics::kBullet) e.bullet = load_bullet_options(cfg, e.control_period_s);

  RoadOptions road_options;
  road_options.lane_width_m = cfg.get_double("env.lane_width_m", road_options.lane_width_m, 0.5, 100.0);
  road_options.sample_spacing_m =
      cfg.get_double("env.road_sample_spacing_m", road_options.sample_spacing_m, 1e-3, 10.0);
  validate(e);
  check_start_inside_lane(e, v, road_options.lane_width_m);
  const std::string road_path = cfg.get_path("env.road", assets_dir() + "/roads/test_field.csv");
  setup.road = std::make_shared<const Road>(Road::load_csv(road_path, road_options));
  return setup;
}

LaneKeepingEnv::LaneKeepingEnv(std::shared_ptr<const Road> road, const VehicleParams& vehicle,
                               const LaneKeepingConfig& config)
    : road_(std::move(road)),
      vehicle_(vehicle),
      config_((validate(config), config)),
      model_(vehicle, kmh_to_mps(config.speed_kmh), config.control_period_s) {
  if (!road_) throw ConfigError("lane keeping: no road");
  if (config_.dynamics == Dynamics::kBullet) {
    bullet_ = std::make_unique<BulletVehicle>(vehicle_, config_.bullet, config_.control_period_s);
  }
  check_start_inside_lane(config_, vehicle_, road_->lane_width_m());
  inv_spacing_m_ = 1.0 / road_->sample_spacing_m();
  spec_.name = "lane_keeping";
  spec_.observation_names = {"lateral_offset_m", "heading_error_rad"};
  spec_.action_names = {"front_wheel_angle_rad"};
  spec_.risk_names = {"lane_departure"};
  if (config_.validity_risk > 0.0) spec_.risk_names.push_back("lateral_acceleration");
  spec_.metric_names = {"abs_lateral_m", "beyond_linear_tyres"};
  spec_.action_low = {-config_.steer_limit_rad};
  spec_.action_high = {config_.steer_limit_rad};
  spec_.max_episode_steps = config_.max_episode_steps;
  spec_.control_period_s = config_.control_period_s;
  reset_to(0.0, 0.0, 0.0, {});
}

void LaneKeepingEnv::reset(std::uint64_t seed, std::span<double> observation) {
  Rng rng(seed);
  const double stretch = road_->length_m() / config_.start_stretch_count;
  const double s = stretch * (config_.start_stretch_index + rng.uniform());
  const double d = rng.uniform(-config_.start_lateral_max_m, config_.start_lateral_max_m);
  const double e = rng.uniform(-config_.start_heading_max_rad, config_.start_heading_max_rad);
  reset_to(s, d, e, observation);
}

void LaneKeepingEnv::reset_to(double s_m, double lateral_m, double heading_error_rad,
                              std::span<double> observation) {
  if (!std::isfinite(s_m) || !std::isfinite(lateral_m) || !std::isfinite(heading_error_rad)) {
    throw std::invalid_argument(
        fmt::format("lane keeping reset_to: non-finite start (s {} m, d {} m, e {} rad)", s_m, lateral_m,
                    heading_error_rad));
  }
  if (!observation.empty() && observation.size() != 2) {
    throw std::invalid_argument(
        fmt::format("lane keeping reset: observation buffer of size {}, expected 2", observation.size()));
  }
  const CentreSample c = road_->at(s_m);
  state_ = BicycleState{};
  state_.x_m = c.x_m - lateral_m * c.sin_heading;
  state_.y_m = c.y_m + lateral_m * c.cos_heading;
  state_.yaw_rad = wrap_angle(c.heading_rad + heading_error_rad);
  settle_on_curve(c.curvature_1pm);
  if (bullet_) bullet_->reset(state_, model_.speed_mps());
  info_ = LaneKeepingInfo{};
  info_.speed_mps = model_.speed_mps();
  const double length = road_->length_m();
  const double s_wrapped = s_m - length * std::floor(s_m / length);
  const auto hint = static_cast<std::size_t>(s_wrapped / road_->sample_spacing_m()) % road_->sample_count();
  locate(hint);
  predict_next_hint();
  if (!observation.empty()) observe(observation);
}

void LaneKeepingEnv::settle_on_curve(double curvature_1pm) {
  // A car arriving along the road: steady cornering with the road's local curvature, so a start or
  // a recovery on a curve is not a step input.
  if (!config_.steady_cornering_start) curvature_1pm = 0.0;
  state_.yaw_rate_rps = model_.speed_mps() * curvature_1pm;
  state_.lateral_velocity_mps = model_.steady_state_lateral_velocity_mps(state_.yaw_rate_rps);
}

void LaneKeepingEnv::locate(std::size_t hint) {
  info_.projection = road_->project(state_.x_m, state_.y_m, hint);
  info_.lateral_m = info_.projection.lateral_m;
  info_.heading_error_rad = wrap_angle(state_.yaw_rad - info_.projection.road_heading_rad);
}

void LaneKeepingEnv::predict_next_hint() {
  // Arc length the car covers in the next step, from its motion relative to the road now:
  // ds/dt = (V cos e - v_y sin e) / (1 - kappa d), in small-angle form (it only seeds the search).
  const double e = info_.heading_error_rad, d = info_.lateral_m;
  const double stretch = 1.0 - info_.projection.curvature_1pm * d;  // > 0 while the car is near the road
  const double advance_m = config_.control_period_s *
                           (model_.speed_mps() * (1.0 - 0.5 * e * e) - state_.lateral_velocity_mps * e) /
                           (stretch > 0.1 ? stretch : 1.0);
  const double samples =
      std::clamp(advance_m * inv_spacing_m_ + 0.5, 0.0, static_cast<double>(road_->sample_count() - 1));
  const std::size_t n = road_->sample_count(), i = info_.projection.index + static_cast<std::size_t>(samples);
  next_hint_ = i < n ? i : i % n;
  // The road is megabytes and the car jumps ~90 samples (4 KiB) per step, past what hardware
  // prefetchers predict: fetch the samples the next projection reads while the caller works.
  road_->prefetch(next_hint_, 1, 2);
}

void LaneKeepingEnv::observe(std::span<double> observation) {
  observation[0] = info_.lateral_m;
  observation[1] = info_.heading_error_rad;
}

void LaneKeepingEnv::task_metrics(std::span<double> values) const {
  if (values.size() != 2) return;
  values[0] = std::abs(info_.lateral_m);
  values[1] = info_.beyond_linear_tyres ? 1.0 : 0.0;
}

bool LaneKeepingEnv::outside_lane() const {
  const double half_lane = 0.5 * road_->lane_width_m();
  double extent = 0.0;  // how far the body reaches beyond its centre, sideways to the road
  if (config_.departure_rule == DepartureRule::kBody) {
    extent = 0.5 * vehicle_.body_length_m * std::abs(std::sin(info_.heading_error_rad)) +
             0.5 * vehicle_.body_width_m * std::abs(std::cos(info_.heading_error_rad));
  }
  return std::abs(info_.lateral_m) + extent > half_lane;
}

StepResult LaneKeepingEnv::step(std::span<const double> action, std::span<double> observation,
                                std::span<double> risk) {
  StepResult result;
  if (action.size() != 1 || observation.size() != 2 || risk.size() != spec_.risk_dim()) {
    result.status = StepStatus::kBadBufferSize;
    return result;
  }
  if (!std::isfinite(action[0])) {  // rejected at the boundary: the state never sees it
    result.status = StepStatus::kInvalidAction;
    std::fill(risk.begin(), risk.end(), 0.0);
    observe(observation);
    return result;
  }
  const double steer = std::clamp(action[0], -config_.steer_limit_rad, config_.steer_limit_rad);
  const double previous_s = info_.projection.s_m;
  double lateral_accel = 0.0;
  if (bullet_) {
    lateral_accel = bullet_->step(steer);
    state_ = bullet_->planar_state();
    info_.speed_mps = bullet_->forward_speed_mps();
  } else {
    lateral_accel = model_.step(state_, steer);
  }
  // The road projection starts where the distance driven puts the car (predicted at the end of
  // the last step) and refines: O(1) per step.
  locate(next_hint_);
  info_.steer_rad = steer;
  info_.lateral_accel_mps2 = lateral_accel;
  info_.beyond_linear_tyres = std::abs(lateral_accel) > config_.linear_tyre_limit_mps2;
  double ds = info_.projection.s_m - previous_s;  // unwrap across the loop's seam
  const double length = road_->length_m();
  if (ds < -0.5 * length) ds += length;
  if (ds > 0.5 * length) ds -= length;
  info_.distance_m += ds;
  ++info_.episode_step;

  const double d = info_.lateral_m, e = info_.heading_error_rad;
  result.reward = -(config_.lateral_weight * d * d + config_.heading_weight * e * e);
  info_.departed = outside_lane();
  risk[0] = info_.departed ? config_.departure_risk : 0.0;
  if (risk.size() > 1) risk[1] = info_.beyond_linear_tyres ? config_.validity_risk : 0.0;

  if (info_.departed) {
    if (config_.after_departure == AfterDeparture::kTerminate) {
      result.terminated = true;
    } else {
      // Recovery: back on the centre line at the same arc length, aligned with the road, cornering
      // steadily with its curvature. The reward and risk of this step are those of the departure state.
      const CentreSample c = road_->at(info_.projection.s_m);
      state_.x_m = c.x_m;
      state_.y_m = c.y_m;
      state_.yaw_rad = c.heading_rad;
      settle_on_curve(c.curvature_1pm);
      if (bullet_) bullet_->reset(state_, model_.speed_mps());
      const LaneKeepingInfo departed = info_;
      locate(info_.projection.index);
      observe(observation);
      predict_next_hint();
      info_ = departed;  // info keeps describing the step that departed (before the recovery)
      result.truncated = info_.episode_step >= config_.max_episode_steps;
      return result;
    }
  }
  result.truncated = !result.terminated && info_.episode_step >= config_.max_episode_steps;
  observe(observation);
  predict_next_hint();
  return result;
}

LaneKeepingBaseline load_lane_keeping_baseline(Config& cfg) {
  LaneKeepingBaseline b;
  b.lateral_gain_rad_per_m =
      cfg.get_double("controller.lateral_gain_rad_per_m", b.lateral_gain_rad_per_m, 0.0, 100.0);
  b.heading_gain = cfg.get_double("controller.heading_gain", b.heading_gain, 0.0, 100.0);
  b.max_steer_rad = cfg.get_double("controller.max_steer_rad", b.max_steer_rad, 0.0, 1.2);
  return b;
}

LaneKeepingEvaluation evaluate_lane_keeping(const LaneKeepingSetup& setup, const LaneKeepingPolicy& policy,
                                            int episodes, std::uint64_t seed) {
  LaneKeepingEvaluation ev;
  Rng seeds(seed);
  double sum_return = 0.0, sum_return_sq = 0.0, sum_abs_d = 0.0, sum_abs_e = 0.0, sum_risk = 0.0;
  long beyond = 0;
  double obs[2], risk[2], act[1];
  for (int k = 0; k < episodes; ++k) {
    LaneKeepingConfig config = setup.env;
    config.start_stretch_index = k % config.start_stretch_count;
    LaneKeepingEnv env(setup.road, setup.vehicle, config);
    env.reset(seeds.next_u64(), obs);
    double episode_return = 0.0;
    for (;;) {
      act[0] = policy(obs[0], obs[1]);
      const StepResult r = env.step(act, obs, std::span<double>(risk, env.spec().risk_dim()));
      if (r.status != StepStatus::kOk)
        throw ConfigError("evaluation: the policy returned a non-finite steer angle");
      const LaneKeepingInfo& info = env.info();
      episode_return += r.reward;
      sum_risk += risk[0];
      sum_abs_d += std::abs(info.lateral_m);
      sum_abs_e += std::abs(info.heading_error_rad);
      ev.max_abs_lateral_m = std::max(ev.max_abs_lateral_m, std::abs(info.lateral_m));
      ev.max_abs_lateral_accel_mps2 =
          std::max(ev.max_abs_lateral_accel_mps2, std::abs(info.lateral_accel_mps2));
      beyond += info.beyond_linear_tyres ? 1 : 0;
      ev.departures += info.departed ? 1 : 0;
      ++ev.steps;
      if (r.terminated || r.truncated) break;
    }
    sum_return += episode_return;
    sum_return_sq += episode_return * episode_return;
    ++ev.episodes;
  }
  if (ev.episodes > 0) {
    const double n = ev.episodes, steps = static_cast<double>(ev.steps);
    ev.mean_return = sum_return / n;
    ev.std_return = std::sqrt(std::max(0.0, sum_return_sq / n - ev.mean_return * ev.mean_return));
    ev.mean_abs_lateral_m = sum_abs_d / steps;
    ev.mean_abs_heading_error_rad = sum_abs_e / steps;
    ev.mean_risk_per_episode = sum_risk / n;
    ev.beyond_linear_tyres_fraction = static_cast<double>(beyond) / steps;
  }
  return ev;
}

}  // namespace kerb::sim
