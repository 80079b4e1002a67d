// The Bullet car against the bicycle model and against kinematics: where they must agree, where
// they must differ, and that the physics world is deterministic.
#include "kerb/sim/bullet_vehicle.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::sim {
namespace {

constexpr double kPeriod = 0.1;

struct Steady {
  double yaw_rate_rps = 0.0, lateral_velocity_mps = 0.0, lateral_accel_mps2 = 0.0, speed_mps = 0.0;
};

// Drives straight for 1 s, then holds `steer` for `seconds`; the state at the end.
Steady drive_steady(BulletVehicle& car, double speed_mps, double steer, double seconds = 6.0) {
  car.reset(BicycleState{}, speed_mps);
  for (int k = 0; k < 10; ++k) car.step(0.0);
  double a = 0.0;
  for (int k = 0; k < static_cast<int>(seconds / kPeriod); ++k) a = car.step(steer);
  const BicycleState s = car.planar_state();
  return {s.yaw_rate_rps, s.lateral_velocity_mps, a, car.forward_speed_mps()};
}

BulletOptions with_tyres(TyreModel tyres) {
  BulletOptions o;
  o.tyres = tyres;
  return o;
}

TEST(BulletVehicle, SitsLevelAtItsRideHeightWithTheStaticAxleLoads) {
  const VehicleParams p;
  BulletVehicle car(p, BulletOptions{}, kPeriod);
  car.reset(BicycleState{}, 10.0);
  for (int k = 0; k < 30; ++k) car.step(0.0);
  EXPECT_NEAR(car.cg_height_m(), p.cg_height_m, 0.005);
  EXPECT_NEAR(car.roll_rad(), 0.0, 1e-4);
  const double front = p.mass_kg * kGravity_mps2 * p.cg_to_rear_axle_m / p.wheelbase_m() / 2.0;
  const double rear = p.mass_kg * kGravity_mps2 * p.cg_to_front_axle_m / p.wheelbase_m() / 2.0;
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(car.wheel(i).in_contact) << i;
    EXPECT_NEAR(car.wheel(i).normal_load_n, i < 2 ? front : rear, 0.02 * front) << i;
  }
}

// Steer for a bicycle-model steady-state lateral acceleration of `g` at `speed_mps`.
double steer_for(double g, double speed_mps) {
  const BicycleModel bicycle(VehicleParams{}, speed_mps, kPeriod);
  return g * kGravity_mps2 / speed_mps / bicycle.steady_state_yaw_rate_gain();
}

TEST(BulletVehicle, SlipTyresAgreeWithTheBicycleModelAtLowLateralAcceleration) {
  // Each wheel carries half its axle's cornering stiffness: below 0.2 g the linear model holds.
  for (const double kmh : {30.0, 50.0, 90.0}) {
    const double v = kmh / 3.6;
    const BicycleModel bicycle(VehicleParams{}, v, kPeriod);
    BulletVehicle car(VehicleParams{}, with_tyres(TyreModel::kSlip), kPeriod);
    for (const double g : {0.05, 0.1, 0.2}) {
      const double steer = steer_for(g, v);
      const Steady s = drive_steady(car, v, steer);
      const double expected = steer * bicycle.steady_state_yaw_rate_gain();
      EXPECT_NEAR(s.yaw_rate_rps / expected, 1.0, 0.02) << kmh << " km/h, " << g << " g";
      EXPECT_NEAR(s.lateral_velocity_mps, bicycle.steady_state_lateral_velocity_mps(expected),
                  0.05 * std::abs(v * expected) / kGravity_mps2 + 0.003)
          << kmh << " km/h, " << g << " g";
      EXPECT_NEAR(s.lateral_accel_mps2 / kGravity_mps2, g, 0.02 * g + 0.002) << kmh << " km/h, " << g << " g";
    }
  }
}

TEST(BulletVehicle, SlipTyresSaturateWhereTheLinearModelDoesNot) {
  // Near the friction limit the Fiala tyre gives less force than the linear one: the car reaches
  // less yaw rate and lateral acceleration than the bicycle model predicts.
  const double v = 90.0 / 3.6;
  BulletVehicle car(VehicleParams{}, with_tyres(TyreModel::kSlip), kPeriod);
  const BicycleModel bicycle(VehicleParams{}, v, kPeriod);
  const double steer = steer_for(0.9, v);
  const Steady s = drive_steady(car, v, steer);
  EXPECT_LT(s.yaw_rate_rps, 0.9 * steer * bicycle.steady_state_yaw_rate_gain());
  EXPECT_LT(s.lateral_accel_mps2, 0.8 * kGravity_mps2);
  EXPECT_GT(s.lateral_accel_mps2, 0.5 * kGravity_mps2);  // still cornering, not spun out
  // And a load-sensitive tyre: the inner wheels carry less than the outer ones.
  EXPECT_LT(car.wheel(0).normal_load_n, 0.8 * car.wheel(1).normal_load_n);
  EXPECT_LT(car.wheel(2).normal_load_n, 0.8 * car.wheel(3).normal_load_n);
  EXPECT_GT(car.roll_rad(), 0.03);  // leaning out of a left turn
}

TEST(BulletVehicle, SmallSlipForceIsHalfTheAxleStiffnessTimesTheSlipAngle) {
  const VehicleParams p;
  const double v = 50.0 / 3.6;
  BulletVehicle car(p, with_tyres(TyreModel::kSlip), kPeriod);
  drive_steady(car, v, steer_for(0.03, v));
  for (int i = 0; i < 4; ++i) {
    const WheelState w = car.wheel(i);
    const double c =
        0.5 * (i < 2 ? p.front_axle_cornering_stiffness_npr : p.rear_axle_cornering_stiffness_npr);
    ASSERT_GT(std::abs(w.slip_angle_rad), 1e-4) << i;
    EXPECT_NEAR(-w.lateral_force_n / (c * std::tan(w.slip_angle_rad)), 1.0, 0.02) << i;
  }
}

TEST(BulletVehicle, StockFrictionTracksTheKinematicYawRate) {
  // Bullet's own side friction removes the contact's sideways slip: r = V delta / L, with no
  // understeer: within 2% from 30 to 90 km/h.
  const VehicleParams p;
  BulletVehicle car(p, with_tyres(TyreModel::kStock), kPeriod);
  for (const double kmh : {30.0, 50.0, 90.0}) {
    const double v = kmh / 3.6;
    for (const double steer : {0.01, 0.02, 0.05}) {
      if (v * v * steer / p.wheelbase_m() > 0.5 * kGravity_mps2) continue;  // stay below saturation
      const Steady s = drive_steady(car, v, steer);
      EXPECT_NEAR(s.yaw_rate_rps / (v * steer / p.wheelbase_m()), 1.0, 0.02) << kmh << " km/h, " << steer;
    }
  }
}

TEST(BulletVehicle, SpeedHoldsAtTheSetSpeed) {
  for (const TyreModel tyres : {TyreModel::kSlip, TyreModel::kStock}) {
    BulletVehicle car(VehicleParams{}, with_tyres(tyres), kPeriod);
    const double v = 50.0 / 3.6;
    car.reset(BicycleState{}, v);
    double worst = 0.0;
    for (int k = 0; k < 100; ++k) {  // straight, then a 0.4 g sine weave
      car.step(k < 20 ? 0.0 : steer_for(0.4, v) * std::sin(0.2 * k));
      worst = std::max(worst, std::abs(car.forward_speed_mps() - v));
    }
    EXPECT_LT(worst, 0.1) << "m/s, tyres " << static_cast<int>(tyres);
  }
}

TEST(BulletVehicle, SameInputsGiveIdenticalTrajectories) {
  const auto run = [](BulletVehicle& car) {
    BicycleState start;
    start.x_m = 1234.5;
    start.y_m = -321.0;
    start.yaw_rad = 0.7;
    start.yaw_rate_rps = 0.05;
    car.reset(start, 15.0);
    std::vector<double> trace;
    for (int k = 0; k < 50; ++k) {
      trace.push_back(car.step(0.05 * std::sin(0.3 * k)));
      const BicycleState s = car.planar_state();
      trace.insert(trace.end(), {s.x_m, s.y_m, s.yaw_rad, s.lateral_velocity_mps, s.yaw_rate_rps});
    }
    return trace;
  };
  for (const TyreModel tyres : {TyreModel::kSlip, TyreModel::kStock}) {
    BulletVehicle a(VehicleParams{}, with_tyres(tyres), kPeriod),
        b(VehicleParams{}, with_tyres(tyres), kPeriod);
    const std::vector<double> first = run(a);
    EXPECT_EQ(run(b), first);  // a fresh world
    EXPECT_EQ(run(a), first);  // the same world after a reset
    const BicycleState s = a.planar_state();
    EXPECT_GT(std::hypot(s.x_m - 1234.5, s.y_m + 321.0), 50.0);  // it went somewhere
  }
}

TEST(BulletVehicle, ResetPlacesThePlanarState) {
  BulletVehicle car(VehicleParams{}, BulletOptions{}, kPeriod);
  BicycleState start;
  start.x_m = 500.25;
  start.y_m = 20.5;
  start.yaw_rad = -2.0;
  start.lateral_velocity_mps = -0.1;
  start.yaw_rate_rps = 0.2;
  car.reset(start, 12.0);
  const BicycleState s = car.planar_state();
  EXPECT_NEAR(s.x_m, start.x_m, 1e-4);
  EXPECT_NEAR(s.y_m, start.y_m, 1e-4);
  EXPECT_NEAR(s.yaw_rad, start.yaw_rad, 1e-6);
  EXPECT_NEAR(s.lateral_velocity_mps, start.lateral_velocity_mps, 1e-6);
  EXPECT_NEAR(s.yaw_rate_rps, start.yaw_rate_rps, 1e-6);
  EXPECT_NEAR(car.forward_speed_mps(), 12.0, 1e-5);
}

TEST(BulletVehicle, RejectsAControlPeriodThatIsNotAWholeNumberOfPhysicsSteps) {
  EXPECT_THAT([] { BulletVehicle(VehicleParams{}, BulletOptions{}, 0.0123); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("env.physics_hz")));
  BulletOptions bad;
  bad.friction_coefficient = -1.0;
  EXPECT_THAT([&] { BulletVehicle(VehicleParams{}, bad, kPeriod); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("vehicle.friction_coefficient")));
}

}  // namespace
}  // namespace kerb::sim
