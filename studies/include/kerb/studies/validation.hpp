// The fidelity study: the 2-DOF bicycle model against the Bullet car (slip and stock tyres) over
// standard vehicle-dynamics manoeuvres at several speeds, with the bicycle model's error, the
// lateral-acceleration range where it holds, and a least-squares fit of its cornering stiffnesses.
#pragma once

#include <string>
#include <vector>

#include "kerb/sim/bullet_vehicle.hpp"
#include "kerb/sim/vehicle.hpp"

namespace kerb::studies {

/// A vehicle model under test.
enum class ValidationModel {
  kBicycle,        ///< the linear bicycle model with sim::VehicleParams' stiffnesses (the paper's)
  kBulletSlip,     ///< the Bullet car with Fiala slip tyres (the reference)
  kBulletStock,    ///< the Bullet car with Bullet's stock friction
  kBicycleFitted,  ///< the bicycle model with stiffnesses fitted to the slip-tyre runs (--fit)
};

/// "bicycle", "bullet_slip", "bullet_stock", "bicycle_fitted".
const char* model_name(ValidationModel model);

/// What to drive. Steer amplitudes are set by a target lateral acceleration: the steer at which the
/// (nominal) bicycle model would corner steadily at that level.
struct ValidationOptions {
  std::vector<double> speeds_kmh{30.0, 50.0, 70.0, 90.0};
  std::vector<double> step_levels_g{0.2, 0.5};  ///< open loop: step steer to these levels, g
  std::vector<double> sine_frequencies_hz{0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 3.0};  ///< open loop: sine steer
  double sine_level_g = 0.2;  ///< sine steer amplitude, as a steady-state level, g
  std::vector<double> circle_levels_g{0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8};  ///< closed loop: circles
                                                                                ///< of radius V^2 / (level g)
  bool double_lane_change = true;       ///< closed loop: the ISO 3888-1 double lane change
  double sample_period_s = 1.0 / 60.0;  ///< control and logging period (a whole number of physics steps)
  double tolerance = 0.05;              ///< the stated error: |steady yaw-rate gain error| within this share
  bool fit = false;          ///< fit the cornering stiffnesses to the slip-tyre runs and test the fit
  double fit_limit_g = 0.3;  ///< the fit uses the runs whose |a_y| stays at or below this, g
};

/// One model's trace through a manoeuvre, one entry per sample.
struct ModelTrace {
  ValidationModel model = ValidationModel::kBicycle;
  std::vector<double> steer_rad, x_m, y_m, yaw_rad, vy_mps, r_rps, ay_mps2;
  std::vector<double> path_error_m;  ///< signed lateral offset from the path, m (closed loop; NaN otherwise)
};

/// One manoeuvre at one speed, every model.
struct ManoeuvreRun {
  std::string name;  ///< e.g. "step_steer_0.2g", "sine_1hz", "constant_radius_0.4g", "double_lane_change"
  double speed_kmh = 0.0;
  bool closed_loop = false;
  std::vector<double> t_s;         ///< sample times, s
  std::vector<ModelTrace> models;  ///< the bicycle model first
};

/// A bicycle model's error against a Bullet car over one run: (bicycle, bullet_slip),
/// (bicycle, bullet_stock) and, with --fit, (bicycle_fitted, bullet_slip). Errors are model - reference.
struct RunMetrics {
  std::string manoeuvre;
  double speed_kmh = 0.0;
  ValidationModel model = ValidationModel::kBicycle;         ///< the bicycle model judged
  ValidationModel reference = ValidationModel::kBulletSlip;  ///< the physics car it is judged against
  double yaw_rate_rmse_rps = 0.0;                            ///< RMS of r_model - r_reference
  double yaw_rate_peak_error_rps = 0.0;                      ///< max |r_model - r_reference|
  double yaw_rate_nrmse = 0.0;                               ///< yaw-rate RMSE / max |r_reference|
  double lateral_velocity_rmse_mps = 0.0;
  double position_rmse_m = 0.0;       ///< RMS distance between the two CG positions
  double path_rmse_m = 0.0;           ///< the reference's RMS path error (closed loop; NaN otherwise)
  double model_path_rmse_m = 0.0;     ///< the model's RMS path error (closed loop; NaN otherwise)
  double peak_lateral_accel_g = 0.0;  ///< max |a_y| of the reference, g
};

/// Steady cornering on a circle (closed loop), averaged over the last seconds of the run.
struct SteadyPoint {
  double speed_kmh = 0.0, target_g = 0.0;
  ValidationModel model = ValidationModel::kBicycle;
  double radius_m = 0.0, steer_rad = 0.0, yaw_rate_rps = 0.0, lateral_velocity_mps = 0.0,
         lateral_accel_g = 0.0;
  double yaw_rate_gain_1ps = 0.0;  ///< r / delta, 1/s
  double gain_error = 0.0;         ///< gain / bicycle gain - 1 (0 for the bicycle)
  double path_error_m = 0.0;       ///< mean lateral offset from the circle, m
};

/// Response to a sine steer: the yaw rate's and lateral acceleration's fundamental over the input's.
struct FrequencyPoint {
  double speed_kmh = 0.0, frequency_hz = 0.0;
  ValidationModel model = ValidationModel::kBicycle;
  double yaw_rate_gain_1ps = 0.0, yaw_rate_phase_deg = 0.0, lateral_accel_gain_mps2_per_rad = 0.0;
  double gain_error = 0.0;       ///< gain / bicycle gain - 1
  double phase_error_deg = 0.0;  ///< phase - bicycle phase
};

/// Where a bicycle model holds against a Bullet car: per speed, the steady levels at which the
/// bicycle's yaw-rate gain is within the tolerance of the car's (gain_model / gain_reference - 1),
/// counted from the lowest level up to the first that is not.
struct ValidityRange {
  double speed_kmh = 0.0;
  ValidationModel model = ValidationModel::kBicycle;         ///< the bicycle model judged
  ValidationModel reference = ValidationModel::kBulletSlip;  ///< the physics car
  /// the reference's a_y (g) at the last level of the unbroken valid run (0: none)
  double valid_up_to_g = 0.0;
  /// the reference's a_y (g) at the first level beyond the tolerance (NaN: none)
  double first_invalid_g = 0.0;
  double worst_error_in_range = 0.0;  ///< largest |gain error| within the valid range
};

/// Least-squares cornering stiffnesses from one model's low-frequency runs (equation error of the
/// bicycle model's two equations, in newtons, on central-difference derivatives).
struct StiffnessFit {
  ValidationModel source = ValidationModel::kBulletSlip;
  double front_axle_npr = 0.0, rear_axle_npr = 0.0;  ///< fitted C_f, C_r (per axle), N/rad
  long samples = 0;
  double residual_rms_n = 0.0;  ///< RMS equation residual, N
};

/// Everything a validation measured.
struct ValidationReport {
  ValidationOptions options;
  sim::VehicleParams vehicle;
  sim::BulletOptions bullet;
  std::vector<ManoeuvreRun> runs;
  std::vector<RunMetrics> metrics;
  std::vector<SteadyPoint> steady;
  std::vector<FrequencyPoint> frequency;
  std::vector<ValidityRange> validity;
  std::vector<StiffnessFit> fits;  ///< empty unless options.fit
  double seconds = 0.0;            ///< wall time, s
};

/// Drives every model through every manoeuvre at every speed. Throws ConfigError on bad options.
ValidationReport run_validation(const sim::VehicleParams& vehicle, const sim::BulletOptions& bullet,
                                const ValidationOptions& options);

/// Fits C_f and C_r to the samples of `source` in the low-frequency runs (constant radius and step
/// steer) where its |a_y| stays <= limit_g (see StiffnessFit); the sine and lane-change runs are left
/// out, to test the fit on. (The Bullet car rolls at about 1.5 Hz, a degree of freedom the bicycle
/// model lacks: an equation-error fit on faster inputs would absorb the roll into the stiffnesses.)
/// Throws ConfigError when fewer than 10 samples qualify.
StiffnessFit fit_cornering_stiffness(const sim::VehicleParams& vehicle, const std::vector<ManoeuvreRun>& runs,
                                     ValidationModel source, double sample_period_s, double limit_g);

/// The centre line of ISO 3888-1's double lane change for a car `body_width_m` wide: lateral offset
/// y at distance x along the track (20 m lead-in, then 15 m entry lane, 30 m change, 25 m offset lane,
/// 25 m change back, exit), m.
double double_lane_change_offset_m(double x_m, double body_width_m);

}  // namespace kerb::studies
