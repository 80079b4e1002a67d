#include "kerb/sim/vehicle.hpp"

#include <fmt/format.h>

#include <cmath>

#include "kerb/sim/config.hpp"

namespace kerb::sim {

void validate(const VehicleParams& p) {
  const std::pair<const char*, double> positive[] = {
      {"mass_kg", p.mass_kg},
      {"yaw_inertia_kgm2", p.yaw_inertia_kgm2},
      {"cg_to_front_axle_m", p.cg_to_front_axle_m},
      {"cg_to_rear_axle_m", p.cg_to_rear_axle_m},
      {"front_axle_cornering_stiffness_npr", p.front_axle_cornering_stiffness_npr},
      {"rear_axle_cornering_stiffness_npr", p.rear_axle_cornering_stiffness_npr},
      {"track_width_m", p.track_width_m},
      {"wheel_radius_m", p.wheel_radius_m},
      {"cg_height_m", p.cg_height_m},
      {"body_length_m", p.body_length_m},
      {"body_width_m", p.body_width_m},
  };
  for (const auto& [name, value] : positive) {
    if (!(std::isfinite(value) && value > 0.0)) {
      throw ConfigError(fmt::format("vehicle.{}: must be a positive finite number, got {}", name, value));
    }
  }
  if (p.body_length_m < p.wheelbase_m()) {
    throw ConfigError(
        fmt::format("vehicle.body_length_m: {} m is shorter than the wheelbase l_f + l_r = {} m",
                    p.body_length_m, p.wheelbase_m()));
  }
}

}  // namespace kerb::sim
