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

const KeyTable<LaneKeepingConfig>& lane_keeping_keys() {
  using C = LaneKeepingConfig;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .choice("env.dynamics", &C::dynamics,
                  std::vector<std::pair<std::string, Dynamics>>{{"bicycle", Dynamics::kBicycle},
                                                                {"bullet", Dynamics::kBullet}},
                  "the vehicle model: the paper's 2-DOF bicycle or the Bullet raycast car")
          .real("env.speed_kmh", &C::speed_kmh, 1.0, 200.0, "km/h", "constant longitudinal speed (paper: 50)")
          .real("env.control_period_s", &C::control_period_s, 1e-3, 1.0, "s", "time per step (paper: unstated; 0.1 s)")
          .integer("env.max_episode_steps", &C::max_episode_steps, 1, 100000000, "steps", "time limit of an episode")
          .real("env.steer_limit_rad", &C::steer_limit_rad, 1e-3, 1.2, "rad", "actions are clipped to +-this (paper: pi/4)")
          .real("env.start_lateral_max_m", &C::start_lateral_max_m, 0.0, 100.0, "m", "start offset d uniform in +-this")
          .real("env.start_heading_max_rad", &C::start_heading_max_rad, 0.0, 1.0, "rad",
                "start heading error uniform in +-this")
          .real("env.reward_lateral_weight", &C::lateral_weight, 0.0, 1e6, "1/m^2",
                "reward = -lateral_weight d^2 - heading_weight e^2 (paper: 100/9)")
          .real("env.reward_heading_weight", &C::heading_weight, 0.0, 1e6, "1/rad^2", "see env.reward_lateral_weight (paper: 1)")
          .real("env.departure_risk", &C::departure_risk, 0.0, 1e6, "risk units", "risk of a lane departure (paper: 100)")
          .choice("env.departure_rule", &C::departure_rule,
                  std::vector<std::pair<std::string, DepartureRule>>{{"centre", DepartureRule::kCentre},
                                                                     {"body", DepartureRule::kBody}},
                  "a departure: the centre of gravity leaves the lane, or any corner of the body does")
          .choice("env.after_departure", &C::after_departure,
                  std::vector<std::pair<std::string, AfterDeparture>>{{"recover", AfterDeparture::kRecover},
                                                                      {"terminate", AfterDeparture::kTerminate}},
                  "after a departure the car is put back on the lane, or the episode ends")
          .real(
              "env.linear_tyre_limit_g", [](const C& c) { return c.linear_tyre_limit_mps2 / kGravity_mps2; },
              [](C& c, double g) { c.linear_tyre_limit_mps2 = g * kGravity_mps2; }, 0.01, 5.0, "g",
              "|a_y| above this is outside the linear-tyre range, where the bicycle model stops being valid")
          .real("env.validity_risk", &C::validity_risk, 0.0, 1e6, "risk units",
                "> 0: a second risk, lateral_acceleration, of this per step beyond env.linear_tyre_limit_g")
          .flag("env.steady_cornering_start", &C::steady_cornering_start,
                "starts and recoveries corner steadily with the road (else yaw rate and v_y start at 0)")
          .integer("env.start_stretch_count", &C::start_stretch_count, 1, 1000000, "",
                   "the loop is cut into this many equal stretches for the starts")
          .integer("env.start_stretch_index", &C::start_stretch_index, 0, 999999, "",
                   "starts are drawn from this stretch (below env.start_stretch_count)");
  return keys;
}

void validate(const LaneKeepingConfig& c) {
  lane_keeping_keys().check<ConfigError>(c);
  require(c.start_stretch_index < c.start_stretch_count, "start_stretch_index", c.start_stretch_index,
          "must be in [0, start_stretch_count)");
}

const KeyTable<RoadSource>& road_keys() {
  using C = RoadSource;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .real(
              "env.lane_width_m", [](const C& c) { return c.options.lane_width_m; },
              [](C& c, double v) { c.options.lane_width_m = v; }, 0.5, 100.0, "m",
              "lane (road) width; the paper's test road is 3 m wide")
          .real(
              "env.road_sample_spacing_m", [](const C& c) { return c.options.sample_spacing_m; },
              [](C& c, double v) { c.options.sample_spacing_m = v; }, 1e-3, 10.0, "m",
              "target spacing of the resampled centre line (the paper's GPS spacing: 0.015)")
          .path("env.road", &C::path, "assets/roads/test_field.csv",
                "the road's survey CSV (x_m,y_m per line; assets/roads/README.md)");
  return keys;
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
  BulletOptions b;
  bullet_keys().read(cfg, b);
  validate(b);
  physics_steps_per_period(b, control_period_s);
  return b;
}

LaneKeepingSetup load_lane_keeping(Config& cfg) {
  LaneKeepingSetup setup;
  LaneKeepingConfig& e = setup.env;
  lane_keeping_keys().read(cfg, e);

  VehicleParams& v = setup.vehicle;
  vehicle_keys().read(cfg, v);
  validate(v);
  // Read only for Bullet: set for the bicycle, they stay unread, and unread keys are errors.
  if (e.dynamics == Dynamics::kBullet) e.bullet = load_bullet_options(cfg, e.control_period_s);

  RoadSource road;
  road_keys().read(cfg, road);
  validate(e);
  check_start_inside_lane(e, v, road.options.lane_width_m);
  setup.road = std::make_shared<const Road>(Road::load_csv(road.path, road.options));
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
  spec_.metric_names = {kAbsLateralMetric, kBeyondLinearTyresMetric};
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
  const std::size_t n = road_->sample_count(), advance = static_cast<std::size_t>(samples);
  const auto on_loop = [n](std::size_t j) { return j < n ? j : j % n; };
  next_hint_ = on_loop(info_.projection.index + advance);
  // The road is megabytes and the car jumps ~90 samples (4 KiB) per step, past what hardware
  // prefetchers predict: fetch the samples the next projection reads while the caller works, and
  // those of the step after (one step, ~100 ns, is shorter than a fetch from memory can take).
  road_->prefetch(next_hint_, 1, 2);
  road_->prefetch(on_loop(next_hint_ + advance), 1, 2);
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

const KeyTable<LaneKeepingBaseline>& lane_keeping_baseline_keys() {
  using C = LaneKeepingBaseline;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .real("controller.lateral_gain_rad_per_m", &C::lateral_gain_rad_per_m, 0.0, 100.0, "rad/m",
                "the baseline's steer per metre of lateral offset")
          .real("controller.heading_gain", &C::heading_gain, 0.0, 100.0, "rad/rad",
                "the baseline's steer per radian of heading error")
          .real("controller.max_steer_rad", &C::max_steer_rad, 0.0, 1.2, "rad", "the baseline's steer limit");
  return keys;
}

LaneKeepingBaseline load_lane_keeping_baseline(Config& cfg) {
  LaneKeepingBaseline b;
  lane_keeping_baseline_keys().read(cfg, b);
  return b;
}

}  // namespace kerb::sim
