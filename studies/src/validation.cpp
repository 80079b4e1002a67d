#include "kerb/studies/validation.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/road.hpp"

namespace kerb::studies {

using sim::BicycleModel;
using sim::BicycleState;
using sim::BulletOptions;
using sim::BulletVehicle;
using sim::ConfigError;
using sim::kGravity_mps2;
using sim::physics_steps_per_period;
using sim::TyreModel;
using sim::VehicleParams;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = std::numbers::pi;

// A model behind one interface: reset to a planar state at a speed, step with a steer angle.
class TestVehicle {
 public:
  virtual ~TestVehicle() = default;
  virtual void reset(const BicycleState& state, double speed_mps) = 0;
  virtual void step(double steer_rad) = 0;  // one sample period
  virtual BicycleState state() const = 0;
  virtual double lateral_accel_mps2() const = 0;  // at the end of the step
};

class BicycleVehicle final : public TestVehicle {
 public:
  BicycleVehicle(const VehicleParams& p, double period_s) : params_(p), period_s_(period_s) {}
  void reset(const BicycleState& s, double speed_mps) override {
    if (!model_ || model_->speed_mps() != speed_mps)
      model_ = std::make_unique<BicycleModel>(params_, speed_mps, period_s_);
    state_ = s;
    steer_ = 0.0;
  }
  void step(double steer_rad) override {
    model_->step(state_, steer_rad);
    steer_ = steer_rad;
  }
  BicycleState state() const override { return state_; }
  double lateral_accel_mps2() const override { return model_->lateral_acceleration_mps2(state_, steer_); }

 private:
  VehicleParams params_;
  double period_s_;
  std::unique_ptr<BicycleModel> model_;
  BicycleState state_;
  double steer_ = 0.0;
};

class PhysicsVehicle final : public TestVehicle {
 public:
  PhysicsVehicle(const VehicleParams& p, const BulletOptions& o, double period_s) : car_(p, o, period_s) {}
  void reset(const BicycleState& s, double speed_mps) override { car_.reset(s, speed_mps); }
  void step(double steer_rad) override { car_.step(steer_rad); }
  BicycleState state() const override { return car_.planar_state(); }
  double lateral_accel_mps2() const override { return car_.lateral_accel_mps2(); }

 private:
  BulletVehicle car_;
};

// A path for the closed-loop driver: the signed offset of a point from it (left of the path's
// direction positive) and the point a look-ahead distance further along.
struct Path {
  std::function<double(double x, double y)> offset_m;
  std::function<void(double x, double y, double ahead_m, double& tx, double& ty)> target;
  double start_heading_rad = 0.0;
  double start_curvature_1pm = 0.0;
};

Path circle_path(double radius_m) {  // counter-clockwise through the origin, heading +x, centre (0, R)
  Path p;
  p.offset_m = [radius_m](double x, double y) { return radius_m - std::hypot(x, y - radius_m); };
  p.target = [radius_m](double x, double y, double ahead_m, double& tx, double& ty) {
    const double angle = std::atan2(y - radius_m, x) + ahead_m / radius_m;
    tx = radius_m * std::cos(angle);
    ty = radius_m + radius_m * std::sin(angle);
  };
  p.start_curvature_1pm = 1.0 / radius_m;
  return p;
}

Path lane_change_path(double body_width_m) {  // y = f(x), nearly along +x
  Path p;
  p.offset_m = [body_width_m](double x, double y) {
    const double h = 0.01;
    const double slope = (double_lane_change_offset_m(x + h, body_width_m) -
                          double_lane_change_offset_m(x - h, body_width_m)) /
                         (2 * h);
    return (y - double_lane_change_offset_m(x, body_width_m)) / std::sqrt(1.0 + slope * slope);
  };
  p.target = [body_width_m](double x, double, double ahead_m, double& tx, double& ty) {
    tx = x + ahead_m;
    ty = double_lane_change_offset_m(tx, body_width_m);
  };
  return p;
}

// The one path-following driver every model gets: pure pursuit from the CG (curvature
// 2 y_t / l^2 to a point l ahead on the path, l = max(4 m, 0.6 s x V)) plus integral action on the
// path offset, so that steady cornering ends on the circle whatever the model's understeer.
class Driver {
 public:
  Driver(double wheelbase_m, double speed_mps, double period_s)
      : wheelbase_m_(wheelbase_m), ahead_m_(std::max(4.0, 0.6 * speed_mps)), period_s_(period_s) {}
  double steer_rad(const BicycleState& s, const Path& path) {
    double tx = 0.0, ty = 0.0;
    path.target(s.x_m, s.y_m, ahead_m_, tx, ty);
    const double c = std::cos(s.yaw_rad), sn = std::sin(s.yaw_rad);
    const double dx = tx - s.x_m, dy = ty - s.y_m;
    const double forward = c * dx + sn * dy, left = -sn * dx + c * dy;
    const double curvature = 2.0 * left / (forward * forward + left * left);
    integral_ += path.offset_m(s.x_m, s.y_m) * period_s_;
    return std::atan(wheelbase_m_ * curvature) - kIntegralGain * integral_;
  }

 private:
  static constexpr double kIntegralGain = 0.03;  // rad per metre-second of offset
  double wheelbase_m_, ahead_m_, period_s_;
  double integral_ = 0.0;
};

// How a manoeuvre is driven; replayed for every model.
struct ManoeuvreSpec {
  std::string name;
  double speed_kmh = 0.0;
  double duration_s = 0.0;
  std::function<double(double t)> open_loop_steer;  // empty: closed loop on `path`
  Path path;
  double target_g = kNaN;      // steady-cornering level (circles, steps)
  double frequency_hz = kNaN;  // sine steer
  double radius_m = kNaN;      // circles
};

ModelTrace drive(TestVehicle& car, ValidationModel model, const ManoeuvreSpec& spec, const VehicleParams& p,
                 double period_s) {
  const double v = spec.speed_kmh / 3.6;
  const int steps = static_cast<int>(std::lround(spec.duration_s / period_s));
  BicycleState start;
  start.yaw_rad = spec.path.start_heading_rad;
  if (spec.path.start_curvature_1pm != 0.0) {  // arriving on the circle: the bicycle's steady cornering
    const BicycleModel nominal(p, v, period_s);
    start.yaw_rate_rps = v * spec.path.start_curvature_1pm;
    start.lateral_velocity_mps = nominal.steady_state_lateral_velocity_mps(start.yaw_rate_rps);
  }
  car.reset(start, v);
  Driver driver(p.wheelbase_m(), v, period_s);
  ModelTrace trace;
  trace.model = model;
  for (auto* column : {&trace.steer_rad, &trace.x_m, &trace.y_m, &trace.yaw_rad, &trace.vy_mps, &trace.r_rps,
                       &trace.ay_mps2, &trace.path_error_m})
    column->reserve(static_cast<std::size_t>(steps));
  for (int k = 0; k < steps; ++k) {
    const BicycleState now = car.state();
    const double steer =
        spec.open_loop_steer ? spec.open_loop_steer(k * period_s) : driver.steer_rad(now, spec.path);
    car.step(steer);
    const BicycleState s = car.state();
    trace.steer_rad.push_back(steer);
    trace.x_m.push_back(s.x_m);
    trace.y_m.push_back(s.y_m);
    trace.yaw_rad.push_back(s.yaw_rad);
    trace.vy_mps.push_back(s.lateral_velocity_mps);
    trace.r_rps.push_back(s.yaw_rate_rps);
    trace.ay_mps2.push_back(car.lateral_accel_mps2());
    trace.path_error_m.push_back(spec.open_loop_steer ? kNaN : spec.path.offset_m(s.x_m, s.y_m));
  }
  return trace;
}

double rms(const std::vector<double>& a, const std::vector<double>& b) {
  double sum = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
  return a.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(a.size()));
}

double rms_of(const std::vector<double>& a) {
  double sum = 0.0;
  for (const double x : a) sum += x * x;
  return a.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(a.size()));
}

double max_abs(const std::vector<double>& a) {
  double m = 0.0;
  for (const double x : a) m = std::max(m, std::abs(x));
  return m;
}

RunMetrics compare(const ManoeuvreRun& run, const ModelTrace& m, const ModelTrace& ref) {
  RunMetrics r;
  r.manoeuvre = run.name;
  r.speed_kmh = run.speed_kmh;
  r.model = m.model;
  r.reference = ref.model;
  r.yaw_rate_rmse_rps = rms(m.r_rps, ref.r_rps);
  for (std::size_t i = 0; i < m.r_rps.size(); ++i)
    r.yaw_rate_peak_error_rps = std::max(r.yaw_rate_peak_error_rps, std::abs(m.r_rps[i] - ref.r_rps[i]));
  const double peak = max_abs(ref.r_rps);
  r.yaw_rate_nrmse = peak > 0.0 ? r.yaw_rate_rmse_rps / peak : 0.0;
  r.lateral_velocity_rmse_mps = rms(m.vy_mps, ref.vy_mps);
  double sum = 0.0;
  for (std::size_t i = 0; i < m.x_m.size(); ++i) {
    const double dx = m.x_m[i] - ref.x_m[i], dy = m.y_m[i] - ref.y_m[i];
    sum += dx * dx + dy * dy;
  }
  r.position_rmse_m = m.x_m.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(m.x_m.size()));
  r.path_rmse_m = run.closed_loop ? rms_of(ref.path_error_m) : kNaN;
  r.model_path_rmse_m = run.closed_loop ? rms_of(m.path_error_m) : kNaN;
  r.peak_lateral_accel_g = max_abs(ref.ay_mps2) / kGravity_mps2;
  return r;
}

// The (bicycle model, physics car) pairs a run is judged on.
std::vector<std::pair<const ModelTrace*, const ModelTrace*>> pairs(const ManoeuvreRun& run) {
  const auto find = [&](ValidationModel m) -> const ModelTrace* {
    for (const ModelTrace& t : run.models)
      if (t.model == m) return &t;
    return nullptr;
  };
  std::vector<std::pair<const ModelTrace*, const ModelTrace*>> out;
  const ModelTrace *bicycle = find(ValidationModel::kBicycle),
                   *fitted = find(ValidationModel::kBicycleFitted),
                   *slip = find(ValidationModel::kBulletSlip), *stock = find(ValidationModel::kBulletStock);
  if (bicycle && slip) out.emplace_back(bicycle, slip);
  if (bicycle && stock) out.emplace_back(bicycle, stock);
  if (fitted && slip) out.emplace_back(fitted, slip);
  return out;
}

// Mean of the last `count` entries.
double tail_mean(const std::vector<double>& a, std::size_t count) {
  count = std::min(count, a.size());
  double sum = 0.0;
  for (std::size_t i = a.size() - count; i < a.size(); ++i) sum += a[i];
  return count ? sum / static_cast<double>(count) : kNaN;
}

// Complex amplitude of the fundamental at `omega` of samples y at times t (least squares on
// sin, cos and a constant).
std::complex<double> fundamental(const std::vector<double>& t, const std::vector<double>& y, double omega) {
  Eigen::MatrixXd a(static_cast<Eigen::Index>(t.size()), 3);
  Eigen::VectorXd b(static_cast<Eigen::Index>(t.size()));
  for (std::size_t i = 0; i < t.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    a(k, 0) = std::sin(omega * t[i]);
    a(k, 1) = std::cos(omega * t[i]);
    a(k, 2) = 1.0;
    b(k) = y[i];
  }
  const Eigen::Vector3d c = a.colPivHouseholderQr().solve(b);
  return {c(0), c(1)};  // y = Im(A e^{i w t}) with A = c0 + i c1
}

double wrap_degrees(double d) {
  while (d > 180.0) d -= 360.0;
  while (d <= -180.0) d += 360.0;
  return d;
}

std::string level_name(double g) {
  return fmt::format("{:g}g", g);
}

void check(const ValidationOptions& o, const BulletOptions& bullet) {
  const auto positive_list = [](const std::vector<double>& v, const char* name, double hi) {
    for (const double x : v)
      if (!(std::isfinite(x) && x > 0.0 && x <= hi))
        throw ConfigError(fmt::format("validate: {} {} must be in (0, {}]", name, x, hi));
  };
  if (o.speeds_kmh.empty()) throw ConfigError("validate: no speeds");
  positive_list(o.speeds_kmh, "speed (km/h)", 250.0);
  positive_list(o.step_levels_g, "step level (g)", 2.0);
  positive_list(o.sine_frequencies_hz, "sine frequency (Hz)", 0.25 / o.sample_period_s);
  positive_list(o.circle_levels_g, "circle level (g)", 2.0);
  positive_list({o.sine_level_g, o.tolerance, o.fit_limit_g}, "level, tolerance or fit limit", 2.0);
  physics_steps_per_period(bullet, o.sample_period_s);
  for (const double v : o.speeds_kmh)
    if (v < 5.0) throw ConfigError(fmt::format("validate: speed {} km/h is below 5 km/h", v));
}

}  // namespace

const char* model_name(ValidationModel m) {
  switch (m) {
    case ValidationModel::kBicycle:
      return "bicycle";
    case ValidationModel::kBulletSlip:
      return "bullet_slip";
    case ValidationModel::kBulletStock:
      return "bullet_stock";
    case ValidationModel::kBicycleFitted:
      return "bicycle_fitted";
  }
  return "?";
}

double double_lane_change_offset_m(double x, double body_width_m) {
  // ISO 3888-1 cone lanes: entry lane 1.1 b + 0.25 m wide, offset lane 1.2 b + 0.25 m, the offset
  // lane's near edge 1 m beyond the entry lane's far edge; the centre line joins the lane centres
  // with half-cosine transitions over the change sections.
  const double offset = 0.5 * (1.1 * body_width_m + 0.25) + 1.0 + 0.5 * (1.2 * body_width_m + 0.25);
  const double lead = 20.0, entry_end = lead + 15.0, change_end = entry_end + 30.0,
               offset_end = change_end + 25.0, back_end = offset_end + 25.0;
  if (x <= entry_end || x >= back_end) return 0.0;
  if (x < change_end) return 0.5 * offset * (1.0 - std::cos(kPi * (x - entry_end) / 30.0));
  if (x <= offset_end) return offset;
  return 0.5 * offset * (1.0 + std::cos(kPi * (x - offset_end) / 25.0));
}

StiffnessFit fit_cornering_stiffness(const VehicleParams& p, const std::vector<ManoeuvreRun>& runs,
                                     ValidationModel source, double period_s, double limit_g) {
  // m (dv_y/dt + V r) = C_f alpha_f + C_r alpha_r and I_z dr/dt / L = (l_f C_f alpha_f - l_r C_r alpha_r) /
  // L, alpha_f = delta - (v_y + l_f r) / V, alpha_r = -(v_y - l_r r) / V: linear in (C_f, C_r).
  StiffnessFit fit;
  fit.source = source;
  Eigen::Matrix2d normal = Eigen::Matrix2d::Zero();
  Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
  double sum_b2 = 0.0;
  const double m = p.mass_kg, iz = p.yaw_inertia_kgm2, lf = p.cg_to_front_axle_m, lr = p.cg_to_rear_axle_m,
               wheelbase = p.wheelbase_m();
  for (const ManoeuvreRun& run : runs) {
    const bool low_frequency =
        run.name.rfind("constant_radius", 0) == 0 || run.name.rfind("step_steer", 0) == 0;
    if (!low_frequency) continue;
    const double v = run.speed_kmh / 3.6;
    for (const ModelTrace& tr : run.models) {
      // Only runs that stay in the near-linear range throughout (a car that slid or spun at some point
      // is not described by any cornering stiffness, even where its a_y is momentarily small).
      if (tr.model != source || max_abs(tr.ay_mps2) > limit_g * kGravity_mps2) continue;
      for (std::size_t k = 1; k + 1 < tr.r_rps.size(); ++k) {
        const double vy_dot = (tr.vy_mps[k + 1] - tr.vy_mps[k - 1]) / (2 * period_s);
        const double r_dot = (tr.r_rps[k + 1] - tr.r_rps[k - 1]) / (2 * period_s);
        const double steer = 0.5 * (tr.steer_rad[k] + tr.steer_rad[k + 1]);  // held around sample k
        const double af = steer - (tr.vy_mps[k] + lf * tr.r_rps[k]) / v,
                     ar = -(tr.vy_mps[k] - lr * tr.r_rps[k]) / v;
        const Eigen::Vector2d row1(af, ar), row2(lf * af / wheelbase, -lr * ar / wheelbase);
        const double b1 = m * (vy_dot + v * tr.r_rps[k]), b2 = iz * r_dot / wheelbase;
        normal += row1 * row1.transpose() + row2 * row2.transpose();
        rhs += row1 * b1 + row2 * b2;
        sum_b2 += b1 * b1 + b2 * b2;
        ++fit.samples;
      }
    }
  }
  if (fit.samples < 10 || std::abs(normal.determinant()) < 1e-300) {
    throw ConfigError(fmt::format("validate --fit: only {} samples of {} in runs below {} g to fit",
                                  fit.samples, model_name(source), limit_g));
  }
  const Eigen::Vector2d c = normal.ldlt().solve(rhs);
  fit.front_axle_npr = c(0);
  fit.rear_axle_npr = c(1);
  // Residual sum of squares = b^T b - c^T (A^T b) at the least-squares solution.
  const double rss = std::max(0.0, sum_b2 - c.dot(rhs));
  fit.residual_rms_n = std::sqrt(rss / (2.0 * static_cast<double>(fit.samples)));
  return fit;
}

ValidationReport run_validation(const VehicleParams& vehicle, const BulletOptions& bullet,
                                const ValidationOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  sim::validate(vehicle);
  sim::validate(bullet);
  check(options, bullet);
  ValidationReport report;
  report.options = options;
  report.vehicle = vehicle;
  report.bullet = bullet;
  const double period = options.sample_period_s;

  // The manoeuvres.
  std::vector<ManoeuvreSpec> specs;
  for (const double kmh : options.speeds_kmh) {
    const double v = kmh / 3.6;
    const BicycleModel nominal(vehicle, v, period);
    const auto steer_for = [&](double g) {
      return g * kGravity_mps2 / v / nominal.steady_state_yaw_rate_gain();
    };
    for (const double g : options.step_levels_g) {
      ManoeuvreSpec s;
      s.name = "step_steer_" + level_name(g);
      s.speed_kmh = kmh;
      s.duration_s = 6.0;
      const double amplitude = steer_for(g);
      s.open_loop_steer = [amplitude](double t) { return t < 1.0 ? 0.0 : amplitude; };
      s.target_g = g;
      specs.push_back(s);
    }
    for (const double f : options.sine_frequencies_hz) {
      ManoeuvreSpec s;
      s.name = fmt::format("sine_{:g}hz", f);
      s.speed_kmh = kmh;
      s.duration_s = std::max(5.0, 5.0 / f);  // at least 5 cycles; the last 2 are analysed
      const double amplitude = steer_for(options.sine_level_g), omega = 2 * kPi * f;
      s.open_loop_steer = [amplitude, omega](double t) { return amplitude * std::sin(omega * t); };
      s.frequency_hz = f;
      specs.push_back(s);
    }
    for (const double g : options.circle_levels_g) {
      ManoeuvreSpec s;
      s.name = "constant_radius_" + level_name(g);
      s.speed_kmh = kmh;
      s.duration_s = 15.0;
      s.radius_m = v * v / (g * kGravity_mps2);
      s.path = circle_path(s.radius_m);
      s.target_g = g;
      specs.push_back(s);
    }
    if (options.double_lane_change) {
      ManoeuvreSpec s;
      s.name = "double_lane_change";
      s.speed_kmh = kmh;
      s.duration_s = 160.0 / v;
      s.path = lane_change_path(vehicle.body_width_m);
      specs.push_back(s);
    }
  }

  BicycleVehicle bicycle(vehicle, period);
  BulletOptions slip_options = bullet, stock_options = bullet;
  slip_options.tyres = TyreModel::kSlip;
  stock_options.tyres = TyreModel::kStock;
  PhysicsVehicle slip(vehicle, slip_options, period), stock(vehicle, stock_options, period);
  for (const ManoeuvreSpec& spec : specs) {
    ManoeuvreRun run;
    run.name = spec.name;
    run.speed_kmh = spec.speed_kmh;
    run.closed_loop = !spec.open_loop_steer;
    run.models.push_back(drive(bicycle, ValidationModel::kBicycle, spec, vehicle, period));
    run.models.push_back(drive(slip, ValidationModel::kBulletSlip, spec, vehicle, period));
    run.models.push_back(drive(stock, ValidationModel::kBulletStock, spec, vehicle, period));
    for (std::size_t k = 0; k < run.models.front().r_rps.size(); ++k)
      run.t_s.push_back(static_cast<double>(k + 1) * period);
    report.runs.push_back(std::move(run));
  }
  if (options.fit) {
    report.fits.push_back(fit_cornering_stiffness(vehicle, report.runs, ValidationModel::kBulletSlip, period,
                                                  options.fit_limit_g));
    report.fits.push_back(fit_cornering_stiffness(vehicle, report.runs, ValidationModel::kBulletStock, period,
                                                  options.fit_limit_g));
    VehicleParams fitted = vehicle;
    fitted.front_axle_cornering_stiffness_npr = report.fits.front().front_axle_npr;
    fitted.rear_axle_cornering_stiffness_npr = report.fits.front().rear_axle_npr;
    if (!(fitted.front_axle_cornering_stiffness_npr > 0.0 &&
          fitted.rear_axle_cornering_stiffness_npr > 0.0)) {
      throw ConfigError(fmt::format("validate --fit: the fit gave non-positive stiffnesses ({}, {} N/rad)",
                                    fitted.front_axle_cornering_stiffness_npr,
                                    fitted.rear_axle_cornering_stiffness_npr));
    }
    BicycleVehicle fitted_bicycle(fitted, period);
    for (std::size_t i = 0; i < specs.size(); ++i)
      report.runs[i].models.push_back(
          drive(fitted_bicycle, ValidationModel::kBicycleFitted, specs[i], fitted, period));
  }

  // Metrics, steady cornering, frequency response.
  const auto samples_per_second = static_cast<std::size_t>(std::lround(1.0 / period));
  for (std::size_t i = 0; i < specs.size(); ++i) {
    const ManoeuvreSpec& spec = specs[i];
    const ManoeuvreRun& run = report.runs[i];
    for (const auto& [model, reference] : pairs(run))
      report.metrics.push_back(compare(run, *model, *reference));
    if (std::isfinite(spec.radius_m)) {
      double bicycle_gain = kNaN;
      for (const ModelTrace& m : run.models) {
        SteadyPoint p;
        p.speed_kmh = spec.speed_kmh;
        p.target_g = spec.target_g;
        p.model = m.model;
        p.radius_m = spec.radius_m;
        const std::size_t tail = 3 * samples_per_second;
        p.steer_rad = tail_mean(m.steer_rad, tail);
        p.yaw_rate_rps = tail_mean(m.r_rps, tail);
        p.lateral_velocity_mps = tail_mean(m.vy_mps, tail);
        p.lateral_accel_g = tail_mean(m.ay_mps2, tail) / kGravity_mps2;
        p.yaw_rate_gain_1ps = p.yaw_rate_rps / p.steer_rad;
        p.path_error_m = tail_mean(m.path_error_m, tail);
        if (m.model == ValidationModel::kBicycle) bicycle_gain = p.yaw_rate_gain_1ps;
        p.gain_error = p.yaw_rate_gain_1ps / bicycle_gain - 1.0;
        report.steady.push_back(p);
      }
    }
    if (std::isfinite(spec.frequency_hz)) {
      const double omega = 2 * kPi * spec.frequency_hz;
      const auto count = static_cast<std::size_t>(std::lround(2.0 / spec.frequency_hz / period));
      const std::size_t n = run.t_s.size(), first = n > count ? n - count : 0;
      std::vector<double> t_out(run.t_s.begin() + static_cast<std::ptrdiff_t>(first), run.t_s.end());
      std::vector<double> t_in(t_out);
      for (double& t : t_in) t -= 0.5 * period;  // the steer sample is held over the period before
      double bicycle_gain = kNaN, bicycle_phase = kNaN;
      for (const ModelTrace& m : run.models) {
        const auto tail = [&](const std::vector<double>& a) {
          return std::vector<double>(a.begin() + static_cast<std::ptrdiff_t>(first), a.end());
        };
        const std::complex<double> u = fundamental(t_in, tail(m.steer_rad), omega);
        const std::complex<double> r = fundamental(t_out, tail(m.r_rps), omega) / u;
        const std::complex<double> a = fundamental(t_out, tail(m.ay_mps2), omega) / u;
        FrequencyPoint p;
        p.speed_kmh = spec.speed_kmh;
        p.frequency_hz = spec.frequency_hz;
        p.model = m.model;
        p.yaw_rate_gain_1ps = std::abs(r);
        p.yaw_rate_phase_deg = std::arg(r) * 180.0 / kPi;
        p.lateral_accel_gain_mps2_per_rad = std::abs(a);
        if (m.model == ValidationModel::kBicycle) {
          bicycle_gain = p.yaw_rate_gain_1ps;
          bicycle_phase = p.yaw_rate_phase_deg;
        }
        p.gain_error = p.yaw_rate_gain_1ps / bicycle_gain - 1.0;
        p.phase_error_deg = wrap_degrees(p.yaw_rate_phase_deg - bicycle_phase);
        report.frequency.push_back(p);
      }
    }
  }

  // Validity ranges from the steady points, level by level upwards.
  const auto steady_point = [&](double kmh, double level, ValidationModel model) -> const SteadyPoint* {
    for (const SteadyPoint& p : report.steady)
      if (p.speed_kmh == kmh && p.target_g == level && p.model == model) return &p;
    return nullptr;
  };
  const std::pair<ValidationModel, ValidationModel> judged[] = {
      {ValidationModel::kBicycle, ValidationModel::kBulletSlip},
      {ValidationModel::kBicycle, ValidationModel::kBulletStock},
      {ValidationModel::kBicycleFitted, ValidationModel::kBulletSlip}};
  std::vector<double> levels = options.circle_levels_g;
  std::sort(levels.begin(), levels.end());
  for (const double kmh : options.speeds_kmh) {
    for (const auto& [model, reference] : judged) {
      if (!steady_point(kmh, levels.front(), model) || !steady_point(kmh, levels.front(), reference))
        continue;
      ValidityRange range;
      range.speed_kmh = kmh;
      range.model = model;
      range.reference = reference;
      range.first_invalid_g = kNaN;
      for (const double level : levels) {
        const SteadyPoint *m = steady_point(kmh, level, model), *ref = steady_point(kmh, level, reference);
        const double error = m->yaw_rate_gain_1ps / ref->yaw_rate_gain_1ps - 1.0;
        if (!(std::abs(error) <= options.tolerance)) {
          range.first_invalid_g = std::abs(ref->lateral_accel_g);
          break;
        }
        range.valid_up_to_g = std::abs(ref->lateral_accel_g);
        range.worst_error_in_range = std::max(range.worst_error_in_range, std::abs(error));
      }
      report.validity.push_back(range);
    }
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return report;
}

}  // namespace kerb::studies
