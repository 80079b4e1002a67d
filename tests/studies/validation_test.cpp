// The fidelity study's own machinery checked against exact answers: the stiffness fit recovers
// a bicycle model's stiffnesses, the sine analysis matches the model's transfer function, the
// driver settles on the circle at the model's steady gain, and the lane-change path is ISO's.
#include "kerb/studies/validation.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <numbers>

#include "kerb/sim/bicycle.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::studies {
namespace {

using sim::BicycleModel;
using sim::BulletOptions;
using sim::ConfigError;
using sim::VehicleParams;

ValidationOptions small_options() {
  ValidationOptions o;
  o.speeds_kmh = {50.0, 90.0};
  o.step_levels_g = {0.2};
  o.sine_frequencies_hz = {0.5, 2.0};
  o.circle_levels_g = {0.1, 0.2, 0.8};
  return o;
}

const ValidationReport& report() {
  static const ValidationReport r = [] {
    ValidationOptions o = small_options();
    o.fit = true;
    return run_validation(VehicleParams{}, BulletOptions{}, o);
  }();
  return r;
}

TEST(Validation, EveryRunHasEveryModelAndTheTablesAreComplete) {
  const ValidationReport& r = report();
  // 2 speeds x (1 step + 2 sines + 3 circles + 1 lane change)
  ASSERT_EQ(r.runs.size(), 14u);
  for (const ManoeuvreRun& run : r.runs) {
    ASSERT_EQ(run.models.size(), 4u) << run.name;
    EXPECT_EQ(run.models.front().model, ValidationModel::kBicycle);
    for (const ModelTrace& m : run.models) {
      EXPECT_EQ(m.r_rps.size(), run.t_s.size()) << run.name;
      for (const double x : m.r_rps) ASSERT_TRUE(std::isfinite(x)) << run.name << " " << model_name(m.model);
    }
  }
  EXPECT_EQ(r.metrics.size(), 14u * 3u);  // (bicycle, slip), (bicycle, stock), (fitted, slip)
  EXPECT_EQ(r.steady.size(), 2u * 3u * 4u);
  EXPECT_EQ(r.frequency.size(), 2u * 2u * 4u);
  EXPECT_EQ(r.validity.size(), 2u * 3u);
  EXPECT_EQ(r.fits.size(), 2u);
}

TEST(Validation, FitRecoversABicycleModelsOwnStiffnesses) {
  // Runs of bicycle models with known, unequal stiffnesses: the equation-error fit must return them.
  VehicleParams truth;
  truth.front_axle_cornering_stiffness_npr = 110000.0;
  truth.rear_axle_cornering_stiffness_npr = 190000.0;
  ValidationOptions o = small_options();
  const ValidationReport r = run_validation(truth, BulletOptions{}, o);
  const StiffnessFit fit =
      fit_cornering_stiffness(truth, r.runs, ValidationModel::kBicycle, o.sample_period_s, o.fit_limit_g);
  EXPECT_GT(fit.samples, 1000);
  EXPECT_NEAR(fit.front_axle_npr / 110000.0, 1.0, 0.005);
  EXPECT_NEAR(fit.rear_axle_npr / 190000.0, 1.0, 0.005);
  EXPECT_LT(fit.residual_rms_n, 50.0);
}

TEST(Validation, FitOfTheSlipTyreCarIsCloseToTheNominalStiffnesses) {
  // Each wheel carries half the axle's stiffness, so the fit (from low-frequency runs at most 0.3 g)
  // lands near 160 kN/rad; the stock car has no slip, so its "stiffness" is several times that.
  const StiffnessFit& slip = report().fits[0];
  const StiffnessFit& stock = report().fits[1];
  ASSERT_EQ(slip.source, ValidationModel::kBulletSlip);
  EXPECT_NEAR(slip.front_axle_npr / 160000.0, 1.0, 0.06);
  EXPECT_NEAR(slip.rear_axle_npr / 160000.0, 1.0, 0.06);
  EXPECT_GT(stock.front_axle_npr, 3.0 * 160000.0);
}

TEST(Validation, SineAnalysisMatchesTheBicycleTransferFunction) {
  // r / delta (j w) = [0 1] (j w I - A)^-1 B of the continuous model; the logged steer is held over
  // each sample period, which the analysis accounts for, so the sampled run agrees closely.
  for (const FrequencyPoint& p : report().frequency) {
    if (p.model != ValidationModel::kBicycle) continue;
    const BicycleModel model(VehicleParams{}, p.speed_kmh / 3.6, 0.1);
    const double w = 2 * std::numbers::pi * p.frequency_hz;
    const Eigen::Matrix2cd m = std::complex<double>(0, w) * Eigen::Matrix2cd::Identity() -
                               model.system_matrix().cast<std::complex<double>>();
    const std::complex<double> h = (m.inverse() * model.input_vector().cast<std::complex<double>>())(1);
    EXPECT_NEAR(p.yaw_rate_gain_1ps / std::abs(h), 1.0, 0.01) << p.speed_kmh << " km/h " << p.frequency_hz;
    EXPECT_NEAR(p.yaw_rate_phase_deg, std::arg(h) * 180.0 / std::numbers::pi, 1.5)
        << p.speed_kmh << " km/h " << p.frequency_hz;
  }
}

TEST(Validation, DriverSettlesOnTheCircleAtTheModelsSteadyGain) {
  for (const SteadyPoint& p : report().steady) {
    if (p.model != ValidationModel::kBicycle) continue;
    const BicycleModel model(VehicleParams{}, p.speed_kmh / 3.6, 0.1);
    EXPECT_NEAR(p.yaw_rate_gain_1ps / model.steady_state_yaw_rate_gain(), 1.0, 0.005) << p.speed_kmh;
    EXPECT_NEAR(p.lateral_accel_g, p.target_g, 0.01 * p.target_g) << p.speed_kmh;
    EXPECT_LT(std::abs(p.path_error_m), 0.05) << p.speed_kmh << " km/h " << p.target_g << " g";
  }
}

TEST(Validation, TheBicycleHoldsAtLowLateralAccelerationAndFailsNearTheLimit) {
  for (const ValidityRange& v : report().validity) {
    if (v.model != ValidationModel::kBicycle || v.reference != ValidationModel::kBulletSlip) continue;
    EXPECT_GE(v.valid_up_to_g, 0.19) << v.speed_kmh;               // 0.1 and 0.2 g within 5%
    EXPECT_TRUE(std::isfinite(v.first_invalid_g)) << v.speed_kmh;  // 0.8 g is not
    EXPECT_LE(v.worst_error_in_range, 0.05);
  }
  // The stock car is kinematic: at 90 km/h its gain is about 40% above the bicycle's from the start.
  for (const ValidityRange& v : report().validity) {
    if (v.reference == ValidationModel::kBulletStock && v.speed_kmh == 90.0) {
      EXPECT_EQ(v.valid_up_to_g, 0.0);
    }
  }
}

TEST(Validation, DoubleLaneChangeFollowsIsoLaneCentres) {
  const double b = 1.8, offset = 0.5 * (1.1 * b + 0.25) + 1.0 + 0.5 * (1.2 * b + 0.25);
  EXPECT_DOUBLE_EQ(double_lane_change_offset_m(0.0, b), 0.0);
  EXPECT_DOUBLE_EQ(double_lane_change_offset_m(35.0, b), 0.0);             // end of the entry lane
  EXPECT_NEAR(double_lane_change_offset_m(50.0, b), 0.5 * offset, 1e-12);  // middle of the change
  EXPECT_DOUBLE_EQ(double_lane_change_offset_m(70.0, b), offset);          // offset lane
  EXPECT_NEAR(double_lane_change_offset_m(102.5, b), 0.5 * offset, 1e-12);
  EXPECT_DOUBLE_EQ(double_lane_change_offset_m(120.0, b), 0.0);  // exit lane
  EXPECT_NEAR(offset, 3.32, 1e-9);
  for (double x = 0.0; x < 160.0; x += 0.01)  // continuous
    EXPECT_LT(std::abs(double_lane_change_offset_m(x + 0.01, b) - double_lane_change_offset_m(x, b)), 0.0025)
        << x;  // slope <= 0.21
}

TEST(Validation, BadOptionsNameTheProblem) {
  ValidationOptions o = small_options();
  o.sample_period_s = 0.0123;
  EXPECT_THAT([&] { run_validation(VehicleParams{}, BulletOptions{}, o); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("env.physics_hz")));
  o = small_options();
  o.speeds_kmh = {2.0};
  EXPECT_THAT([&] { run_validation(VehicleParams{}, BulletOptions{}, o); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("below 5 km/h")));
  o = small_options();
  o.sine_frequencies_hz = {50.0};
  EXPECT_THAT([&] { run_validation(VehicleParams{}, BulletOptions{}, o); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("sine frequency")));
}

}  // namespace
}  // namespace kerb::studies
