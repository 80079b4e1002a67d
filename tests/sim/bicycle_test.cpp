#include "kerb/sim/bicycle.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "kerb/sim/config.hpp"

namespace kerb::sim {
namespace {

// Rajamani's sedan, written out by hand (not read from VehicleParams' defaults).
constexpr double kMass = 1573.0, kLf = 1.10, kLr = 1.58, kCf = 2 * 80000.0, kCr = 2 * 80000.0;

// The analytic steady-state yaw-rate gain r / delta = V / (L + K V^2), K = (m / L)(l_r / C_f - l_f / C_r).
double analytic_yaw_gain(double v) {
  const double wheelbase = kLf + kLr;
  const double k = kMass / wheelbase * (kLr / kCf - kLf / kCr);
  return v / (wheelbase + k * v * v);
}

TEST(BicycleModel, DefaultsAreRajamanisSedanWithAxleStiffness) {
  const VehicleParams p;
  EXPECT_DOUBLE_EQ(p.mass_kg, kMass);
  EXPECT_DOUBLE_EQ(p.front_axle_cornering_stiffness_npr, kCf);
  EXPECT_DOUBLE_EQ(p.rear_axle_cornering_stiffness_npr, kCr);
  EXPECT_NEAR(p.understeer_gradient_rad_per_mps2(), 1573.0 / 2.68 * (1.58 - 1.10) / 160000.0, 1e-15);
}

TEST(BicycleModel, SteadyStateYawRateMatchesAnalyticGainWithinOnePercent) {
  for (const double speed_kmh : {20.0, 50.0, 90.0, 130.0}) {
    const double v = speed_kmh / 3.6;
    const BicycleModel model(VehicleParams{}, v, 0.1);
    BicycleState s;
    const double steer = 0.01;
    for (int i = 0; i < 300; ++i) model.step(s, steer);  // 30 s: transients long gone
    const double expected = analytic_yaw_gain(v) * steer;
    EXPECT_NEAR(s.yaw_rate_rps, expected, 0.01 * std::abs(expected)) << speed_kmh << " km/h";
    // and the lateral acceleration in steady state is V r
    EXPECT_NEAR(model.lateral_acceleration_mps2(s, steer), v * s.yaw_rate_rps, 1e-9) << speed_kmh << " km/h";
  }
}

TEST(BicycleModel, SteadyStateAt50KmhByHand) {
  // V = 13.889 m/s: K = 1573 / 2.68 * 0.48 / 160000 = 1.7608e-3, L + K V^2 = 2.68 + 0.33966 = 3.01966,
  // gain = 13.8889 / 3.01966 = 4.5995 1/s.
  const BicycleModel model(VehicleParams{}, 50.0 / 3.6, 0.1);
  BicycleState s;
  for (int i = 0; i < 300; ++i) model.step(s, 0.02);
  EXPECT_NEAR(s.yaw_rate_rps / 0.02, 4.5995, 0.01 * 4.5995);
}

TEST(BicycleModel, ZeroSteerKeepsAStraightLine) {
  const BicycleModel model(VehicleParams{}, 50.0 / 3.6, 0.1);
  BicycleState s;
  s.yaw_rad = 0.7;
  for (int i = 0; i < 1000; ++i) model.step(s, 0.0);
  const double distance = 1000 * 0.1 * 50.0 / 3.6;
  EXPECT_NEAR(s.x_m, distance * std::cos(0.7), 1e-9 * distance);
  EXPECT_NEAR(s.y_m, distance * std::sin(0.7), 1e-9 * distance);
  EXPECT_DOUBLE_EQ(s.yaw_rad, 0.7);
  EXPECT_EQ(s.lateral_velocity_mps, 0.0);
  EXPECT_EQ(s.yaw_rate_rps, 0.0);
}

TEST(BicycleModel, OneLongStepEqualsManyShortStepsForTheLateralStates) {
  // The zero-order-hold discretization is exact: one 0.1 s step equals 100 steps of 1 ms.
  const BicycleModel coarse(VehicleParams{}, 50.0 / 3.6, 0.1);
  const BicycleModel fine(VehicleParams{}, 50.0 / 3.6, 0.001);
  BicycleState a, b;
  a.lateral_velocity_mps = b.lateral_velocity_mps = 0.3;
  a.yaw_rate_rps = b.yaw_rate_rps = -0.2;
  coarse.step(a, 0.05);
  for (int i = 0; i < 100; ++i) fine.step(b, 0.05);
  EXPECT_NEAR(a.lateral_velocity_mps, b.lateral_velocity_mps, 1e-10);
  EXPECT_NEAR(a.yaw_rate_rps, b.yaw_rate_rps, 1e-10);
  EXPECT_NEAR(a.yaw_rad, b.yaw_rad, 1e-10);  // the heading change is the exact integral of r
  // the position uses Simpson's rule over the step: fourth order, within 0.1 mm in this hard transient
  EXPECT_NEAR(a.x_m, b.x_m, 1e-4);
  EXPECT_NEAR(a.y_m, b.y_m, 1e-4);
}

TEST(BicycleModel, StableAtLowSpeedWhereForwardEulerDiverges) {
  // At 0.5 m/s the fastest lateral mode has a time constant of a few ms; Euler with 0.1 s explodes.
  const BicycleModel model(VehicleParams{}, 0.5, 0.1);
  const Eigen::Vector2d eig = model.system_matrix().eigenvalues().real();
  EXPECT_LT(eig.minCoeff() * 0.1, -2.0);  // |1 + lambda dt| > 1: forward Euler would diverge
  BicycleState s;
  s.lateral_velocity_mps = 0.2;
  for (int i = 0; i < 1000; ++i) model.step(s, 0.1);
  EXPECT_TRUE(std::isfinite(s.yaw_rate_rps));
  EXPECT_NEAR(s.yaw_rate_rps, analytic_yaw_gain(0.5) * 0.1, 1e-6);
}

TEST(BicycleModel, RejectsInvalidParametersNamingTheField) {
  VehicleParams p;
  p.mass_kg = -1.0;
  EXPECT_THAT([&] { BicycleModel(p, 10.0, 0.1); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("vehicle.mass_kg")));
  p = VehicleParams{};
  p.rear_axle_cornering_stiffness_npr = std::nan("");
  EXPECT_THAT(
      [&] { BicycleModel(p, 10.0, 0.1); },
      testing::ThrowsMessage<ConfigError>(testing::HasSubstr("vehicle.rear_axle_cornering_stiffness_npr")));
  EXPECT_THAT([&] { BicycleModel(VehicleParams{}, 0.0, 0.1); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("speed")));
  EXPECT_THAT([&] { BicycleModel(VehicleParams{}, 10.0, -0.1); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("step")));
}

}  // namespace
}  // namespace kerb::sim
