// The two-degree-of-freedom dynamic bicycle model (lateral velocity, yaw rate) with linear tyres at
// constant longitudinal speed, plus the planar pose kinematics.
#pragma once

#include <Eigen/Core>

#include "kerb/sim/vehicle.hpp"

namespace kerb::sim {

/// State of the bicycle model: planar pose in the world frame and the two lateral degrees of freedom.
struct BicycleState {
  double x_m = 0.0;                   ///< CG position east, m
  double y_m = 0.0;                   ///< CG position north, m
  double yaw_rad = 0.0;               ///< heading of the body x axis, rad, wrapped to (-pi, pi]
  double lateral_velocity_mps = 0.0;  ///< v_y, body-frame lateral velocity of the CG, m/s (left positive)
  double yaw_rate_rps = 0.0;          ///< r, yaw rate, rad/s (counter-clockwise positive)
};

/// Linear 2-DOF bicycle model (Rajamani 2012, eq. 2.31), discretized exactly for one step.
///
/// Continuous model, x = (v_y, r), front steer angle delta, speed V:
///   dv_y/dt = -(C_f + C_r)/(m V) v_y + ((C_r l_r - C_f l_f)/(m V) - V) r + C_f/m delta
///   dr/dt   = (C_r l_r - C_f l_f)/(I_z V) v_y - (C_f l_f^2 + C_r l_r^2)/(I_z V) r + C_f l_f/I_z delta
/// The lateral states use the exact zero-order-hold discretization (matrix exponential), which is
/// stable for every step length and speed (forward Euler is not at low speed). The heading comes
/// from the exact integral of the same solution; the position integrates the world-frame velocity
/// with Simpson's rule over the exact solution at the start, middle and end of the step.
class BicycleModel {
 public:
  /// Precomputes the discretization for `speed_mps` > 0 and step `dt_s` > 0 (throws ConfigError).
  BicycleModel(const VehicleParams& params, double speed_mps, double dt_s);

  /// Advances `state` by one step with the front-wheel angle held at `steer_rad`; returns the
  /// step's peak lateral acceleration a_y = dv_y/dt + V r (largest |a_y| of the start, middle and
  /// end of the step, with its sign), m/s^2.
  double step(BicycleState& state, double steer_rad) const;

  /// Continuous-time lateral acceleration a_y = dv_y/dt + V r of a state under `steer_rad`, m/s^2.
  double lateral_acceleration_mps2(const BicycleState& state, double steer_rad) const;

  /// Steady-state yaw-rate gain r / delta of the linear model, 1/s (V / (L + K V^2)).
  double steady_state_yaw_rate_gain() const;

  /// Lateral velocity of steady cornering at `yaw_rate_rps` (the state that stays put under the
  /// steer angle r / gain), m/s.
  double steady_state_lateral_velocity_mps(double yaw_rate_rps) const;

  /// The continuous-time system matrix A (x' = A x + B delta).
  const Eigen::Matrix2d& system_matrix() const { return a_; }
  /// The continuous-time input vector B.
  const Eigen::Vector2d& input_vector() const { return b_; }
  /// Longitudinal speed V, m/s.
  double speed_mps() const { return speed_mps_; }
  /// Step length, s.
  double dt_s() const { return dt_s_; }

 private:
  double lateral_acceleration(double vy, double r, double steer_rad) const;  // a_y, m/s^2
  // exact zero-order-hold maps over h: x(h) = Ad x0 + Bd delta, integral of x = Aint x0 + Bint delta
  void discretize(double h, Eigen::Matrix2d& ad, Eigen::Vector2d& bd, Eigen::Matrix2d& integral_a,
                  Eigen::Vector2d& integral_b) const;

  Eigen::Matrix2d a_, ad_, integral_a_, half_ad_, half_integral_a_;
  Eigen::Vector2d b_, bd_, integral_b_, half_bd_, half_integral_b_;
  Eigen::Vector2d steady_per_steer_;  // steady-state (v_y, r) per radian of steer
  double speed_mps_ = 0.0;
  double dt_s_ = 0.0;
};

}  // namespace kerb::sim
