#include "kerb/sim/bicycle.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <cmath>
#include <unsupported/Eigen/MatrixFunctions>

#include "kerb/sim/config.hpp"
#include "kerb/sim/fast_math.hpp"
#include "kerb/sim/road.hpp"

namespace kerb::sim {

BicycleModel::BicycleModel(const VehicleParams& p, double speed_mps, double dt_s)
    : speed_mps_(speed_mps), dt_s_(dt_s) {
  validate(p);
  if (!(std::isfinite(speed_mps) && speed_mps >= 0.1)) {
    throw ConfigError(fmt::format("bicycle model: speed {} m/s must be at least 0.1 m/s", speed_mps));
  }
  if (!(std::isfinite(dt_s) && dt_s > 0.0 && dt_s <= 1.0)) {
    throw ConfigError(fmt::format("bicycle model: step {} s must be in (0, 1]", dt_s));
  }
  const double m = p.mass_kg, iz = p.yaw_inertia_kgm2, lf = p.cg_to_front_axle_m, lr = p.cg_to_rear_axle_m;
  const double cf = p.front_axle_cornering_stiffness_npr, cr = p.rear_axle_cornering_stiffness_npr;
  const double v = speed_mps;
  a_ << -(cf + cr) / (m * v), (cr * lr - cf * lf) / (m * v) - v,  //
      (cr * lr - cf * lf) / (iz * v), -(cf * lf * lf + cr * lr * lr) / (iz * v);
  b_ << cf / m, cf * lf / iz;

  steady_per_steer_ = -a_.partialPivLu().solve(b_);  // A x + B delta = 0
  discretize(dt_s, ad_, bd_, integral_a_, integral_b_);
  discretize(0.5 * dt_s, half_ad_, half_bd_, half_integral_a_, half_integral_b_);
}

void BicycleModel::discretize(double h, Eigen::Matrix2d& ad, Eigen::Vector2d& bd, Eigen::Matrix2d& integral_a,
                              Eigen::Vector2d& integral_b) const {
  // Augmented system z = (x, delta, w) with w' = x, so that
  // exp(M h) = [[Ad, Bd, 0], [0, 1, 0], [Aint, Bint, I]]: x(h) = Ad x0 + Bd delta and
  // w(h) = integral of x over [0, h] = Aint x0 + Bint delta (Van Loan 1978).
  Eigen::Matrix<double, 5, 5> aug = Eigen::Matrix<double, 5, 5>::Zero();
  aug.block<2, 2>(0, 0) = a_;
  aug.block<2, 1>(0, 2) = b_;
  aug.block<2, 2>(3, 0) = Eigen::Matrix2d::Identity();
  const Eigen::Matrix<double, 5, 5> e = (aug * h).exp();
  ad = e.block<2, 2>(0, 0);
  bd = e.block<2, 1>(0, 2);
  integral_a = e.block<2, 2>(3, 0);
  integral_b = e.block<2, 1>(3, 2);
}

double BicycleModel::steady_state_yaw_rate_gain() const {
  return steady_per_steer_(1);
}

double BicycleModel::steady_state_lateral_velocity_mps(double yaw_rate_rps) const {
  return steady_per_steer_(0) / steady_per_steer_(1) * yaw_rate_rps;
}

double BicycleModel::lateral_acceleration(double vy, double r, double steer_rad) const {
  return a_(0, 0) * vy + a_(0, 1) * r + b_(0) * steer_rad + speed_mps_ * r;
}

double BicycleModel::lateral_acceleration_mps2(const BicycleState& s, double steer_rad) const {
  return lateral_acceleration(s.lateral_velocity_mps, s.yaw_rate_rps, steer_rad);
}

double BicycleModel::step(BicycleState& s, double steer_rad) const {
  const double vy0 = s.lateral_velocity_mps, r0 = s.yaw_rate_rps;
  // Exact lateral states and heading changes at the middle and the end of the step.
  const double vy_half = half_ad_(0, 0) * vy0 + half_ad_(0, 1) * r0 + half_bd_(0) * steer_rad;
  const double dpsi_half =
      half_integral_a_(1, 0) * vy0 + half_integral_a_(1, 1) * r0 + half_integral_b_(1) * steer_rad;
  const double dpsi = integral_a_(1, 0) * vy0 + integral_a_(1, 1) * r0 + integral_b_(1) * steer_rad;
  s.lateral_velocity_mps = ad_(0, 0) * vy0 + ad_(0, 1) * r0 + bd_(0) * steer_rad;
  s.yaw_rate_rps = ad_(1, 0) * vy0 + ad_(1, 1) * r0 + bd_(1) * steer_rad;

  // Position: Simpson's rule on the world-frame velocity R(psi(t)) (V, v_y(t)), expressed in the
  // frame of the start heading (fourth order; exact on straight lines).
  const double v = speed_mps_;
  double c_half, s_half, c_end, s_end;
  fast_sincos(dpsi_half, s_half, c_half);
  fast_sincos(dpsi, s_end, c_end);
  const double vy1 = s.lateral_velocity_mps;
  const double dx_body =
      dt_s_ / 6.0 * (v + 4.0 * (c_half * v - s_half * vy_half) + (c_end * v - s_end * vy1));
  const double dy_body =
      dt_s_ / 6.0 * (vy0 + 4.0 * (s_half * v + c_half * vy_half) + (s_end * v + c_end * vy1));
  double c, sn;
  fast_sincos(s.yaw_rad, sn, c);
  s.x_m += c * dx_body - sn * dy_body;
  s.y_m += sn * dx_body + c * dy_body;
  s.yaw_rad = wrap_angle(s.yaw_rad + dpsi);
  // Peak |a_y| over the step, sampled at its start (where a steer change makes a_y jump by
  // C_f / m times the change: linear tyres build force without delay), middle and end.
  const double r_half = half_ad_(1, 0) * vy0 + half_ad_(1, 1) * r0 + half_bd_(1) * steer_rad;
  const double a_start = lateral_acceleration(vy0, r0, steer_rad);
  const double a_half = lateral_acceleration(vy_half, r_half, steer_rad);
  const double a_end = lateral_acceleration(s.lateral_velocity_mps, s.yaw_rate_rps, steer_rad);
  double peak = a_start;
  if (std::abs(a_half) > std::abs(peak)) peak = a_half;
  if (std::abs(a_end) > std::abs(peak)) peak = a_end;
  return peak;
}

}  // namespace kerb::sim
