#include "kerb/sim/vehicle.hpp"

#include <fmt/format.h>

#include <cmath>

#include "kerb/sim/config.hpp"
#include "kerb/sim/keys.hpp"

namespace kerb::sim {

const KeyTable<VehicleParams>& vehicle_keys() {
  using C = VehicleParams;
  constexpr double kBig = 1e9;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .real("vehicle.mass_kg", &C::mass_kg, 1.0, kBig, "kg", "total mass")
          .real("vehicle.yaw_inertia_kgm2", &C::yaw_inertia_kgm2, 1e-3, kBig, "kg m^2", "yaw moment of inertia about the CG")
          .real("vehicle.cg_to_front_axle_m", &C::cg_to_front_axle_m, 0.01, 100.0, "m", "l_f, CG to front axle")
          .real("vehicle.cg_to_rear_axle_m", &C::cg_to_rear_axle_m, 0.01, 100.0, "m", "l_r, CG to rear axle")
          .real("vehicle.front_axle_cornering_stiffness_npr", &C::front_axle_cornering_stiffness_npr, 1.0, kBig, "N/rad",
                "C_f, both front tyres together")
          .real("vehicle.rear_axle_cornering_stiffness_npr", &C::rear_axle_cornering_stiffness_npr, 1.0, kBig, "N/rad",
                "C_r, both rear tyres together")
          .real("vehicle.track_width_m", &C::track_width_m, 0.1, 100.0, "m", "distance between left and right wheels")
          .real("vehicle.wheel_radius_m", &C::wheel_radius_m, 0.01, 10.0, "m", "tyre rolling radius")
          .real("vehicle.cg_height_m", &C::cg_height_m, 0.01, 10.0, "m", "CG height above ground")
          .real("vehicle.body_length_m", &C::body_length_m, 0.1, 100.0, "m", "body length (footprint and drawing)")
          .real("vehicle.body_width_m", &C::body_width_m, 0.1, 100.0, "m", "body width (footprint and drawing)");
  return keys;
}

void validate(const VehicleParams& p) {
  vehicle_keys().check<ConfigError>(p);
  if (p.body_length_m < p.wheelbase_m()) {
    throw ConfigError(
        fmt::format("vehicle.body_length_m: {} m is shorter than the wheelbase l_f + l_r = {} m",
                    p.body_length_m, p.wheelbase_m()));
  }
}

}  // namespace kerb::sim
