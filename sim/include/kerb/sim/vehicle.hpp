// Vehicle parameters shared by the bicycle model and (later) the Bullet world and the renderer.
#pragma once

#include <numbers>

#include "kerb/sim/keys.hpp"

namespace kerb::sim {

/// Parameters of a passenger car, SI units. Immutable once validated.
///
/// Defaults: the mid-size sedan of R. Rajamani, "Vehicle Dynamics and Control", 2nd ed., Springer
/// 2012, ch. 2-3 (lateral-control examples): m = 1573 kg, I_z = 2873 kg m^2, l_f = 1.10 m,
/// l_r = 1.58 m, cornering stiffness C_alpha = 80 000 N/rad PER TYRE at both axles. The bicycle
/// model lumps the two tyres of an axle, so the fields below are PER AXLE: 2 x 80 000 = 160 000 N/rad.
/// The geometry fields not in Rajamani's set (track, wheel radius, CG height, body size) are typical
/// mid-size values, used by the physics world and the renderer, not by the bicycle model.
struct VehicleParams {
  double mass_kg = 1573.0;                               ///< total mass, kg
  double yaw_inertia_kgm2 = 2873.0;                      ///< yaw moment of inertia about the CG, kg m^2
  double cg_to_front_axle_m = 1.10;                      ///< l_f, CG to front axle, m
  double cg_to_rear_axle_m = 1.58;                       ///< l_r, CG to rear axle, m
  double front_axle_cornering_stiffness_npr = 160000.0;  ///< C_f, both front tyres together, N/rad
  double rear_axle_cornering_stiffness_npr = 160000.0;   ///< C_r, both rear tyres together, N/rad
  double track_width_m = 1.55;                           ///< distance between left and right wheels, m
  double wheel_radius_m = 0.31;                          ///< tyre rolling radius, m
  double cg_height_m = 0.55;                             ///< CG height above ground, m
  double body_length_m = 4.70;                           ///< body length (for footprint and drawing), m
  double body_width_m = 1.80;                            ///< body width (for footprint and drawing), m

  /// Wheelbase L = l_f + l_r, m.
  double wheelbase_m() const { return cg_to_front_axle_m + cg_to_rear_axle_m; }
  /// Understeer gradient K = (m / L) (l_r / C_f - l_f / C_r), rad / (m/s^2), axle stiffnesses.
  double understeer_gradient_rad_per_mps2() const {
    return mass_kg / wheelbase_m() *
           (cg_to_rear_axle_m / front_axle_cornering_stiffness_npr -
            cg_to_front_axle_m / rear_axle_cornering_stiffness_npr);
  }
};

/// The vehicle.* keys of the bicycle model's parameters: their bounds, units and doc lines.
const KeyTable<VehicleParams>& vehicle_keys();

/// Throws ConfigError naming the first field that is out of its key's bounds or inconsistent.
void validate(const VehicleParams& params);

/// Standard gravity, m/s^2.
inline constexpr double kGravity_mps2 = 9.80665;

}  // namespace kerb::sim
