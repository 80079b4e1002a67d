// Tests of kerb::sim::Road: the spline centre line, projection (exactness on circles, the seam,
// stale hints, no allocation), the shipped test-field loop and every bad-input error.
// Expected values are computed analytically here, never through the code under test.
#include "kerb/sim/road.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

namespace kerb::sim {
namespace {

constexpr double kPi = std::numbers::pi;

/// n points of a circle of radius r about the origin, starting at angle phase, counter-clockwise
/// (or clockwise), without repeating the start.
std::vector<SurveyPoint> circle_points(double r, int n, bool ccw = true, double phase = 0.0) {
  std::vector<SurveyPoint> points;
  for (int i = 0; i < n; ++i) {
    const double a = phase + (ccw ? 1.0 : -1.0) * 2.0 * kPi * i / n;
    points.push_back({r * std::cos(a), r * std::sin(a)});
  }
  return points;
}

/// A stadium: two straights of `straight` m joined by semicircles of radius r, points every
/// `step` m of arc length (counter-clockwise, starting at the middle of the bottom straight).
std::vector<SurveyPoint> stadium_points(double straight, double r, double step) {
  const double arc = kPi * r;
  const double length = 2.0 * straight + 2.0 * arc;
  auto at = [&](double s) -> SurveyPoint {
    s = std::fmod(s + 0.5 * straight, length);  // s = 0 is the bottom straight's middle
    if (s < straight) return {s - 0.5 * straight, -r};
    s -= straight;
    if (s < arc) return {0.5 * straight + r * std::sin(s / r), -r * std::cos(s / r)};
    s -= arc;
    if (s < straight) return {0.5 * straight - s, r};
    s -= straight;
    return {-0.5 * straight - r * std::sin(s / r), r * std::cos(s / r)};
  };
  std::vector<SurveyPoint> points;
  const int n = static_cast<int>(std::round(length / step));
  for (int i = 0; i < n; ++i) points.push_back(at(length * i / n));
  return points;
}

/// Angle difference wrapped to (-pi, pi], computed independently of the code under test.
double angle_diff(double a, double b) {
  double d = std::fmod(a - b, 2.0 * kPi);
  if (d > kPi) d -= 2.0 * kPi;
  if (d <= -kPi) d += 2.0 * kPi;
  return d;
}

/// Distance between two arc lengths on a loop of the given length.
double loop_diff(double a, double b, double length) {
  double d = std::fmod(a - b, length);
  if (d > 0.5 * length) d -= length;
  if (d < -0.5 * length) d += length;
  return d;
}

/// The RoadError message of `build`, or "" when it does not throw.
std::string road_error(const std::function<void()>& build) {
  try {
    build();
  } catch (const RoadError& e) {
    return e.what();
  }
  return "";
}

/// Checks that `build` throws a RoadError whose message contains every one of `parts`.
void expect_road_error(const std::function<void()>& build, std::initializer_list<std::string> parts) {
  const std::string message = road_error(build);
  ASSERT_FALSE(message.empty()) << "no RoadError thrown";
  for (const std::string& part : parts) {
    EXPECT_NE(message.find(part), std::string::npos) << "message: " << message << "\nmissing: " << part;
  }
}

std::string data_file(const std::string& name) {
  return std::string(KERB_TEST_DATA_DIR) + "/roads/" + name;
}
std::string test_field_path() {
  return std::string(KERB_ASSETS_DIR) + "/roads/test_field.csv";
}

/// The shipped loop, built once for all tests.
const Road& test_field() {
  static const Road road = Road::load_csv(test_field_path());
  return road;
}

// make_test_field.py: each half 100 + 6 x S-bend pieces (160) + 80 + 50 + (70 pi - 50) + 50 m.
constexpr double kTestFieldLength = 780.0 + 140.0 * kPi;

// --- the centre line ---------------------------------------------------------------------------

TEST(RoadCentreLine, CircleLengthAndCurvature) {
  const double r = 60.0;
  const Road road = Road::from_points(circle_points(r, 200, true, 0.3), {}, "circle");
  EXPECT_NEAR(road.length_m(), 2.0 * kPi * r, 1e-4 * 2.0 * kPi * r);
  EXPECT_NEAR(road.max_abs_curvature_1pm(), 1.0 / r, 2e-4 / r);
  EXPECT_EQ(road.survey_points().size(), 200u);
  EXPECT_EQ(road.lane_width_m(), 3.0);
  EXPECT_EQ(road.sample_count(), static_cast<std::size_t>(std::round(road.length_m() / 0.015)));
  EXPECT_NEAR(road.sample_spacing_m() * static_cast<double>(road.sample_count()), road.length_m(), 1e-9);
  for (std::size_t i = 0; i < road.sample_count(); i += 97) {
    const CentreSample& c = road.sample(i);
    const double angle = std::atan2(c.y_m, c.x_m);
    EXPECT_NEAR(std::hypot(c.x_m, c.y_m), r, 1e-6) << "sample " << i;
    EXPECT_NEAR(c.curvature_1pm, 1.0 / r, 2e-4 / r) << "sample " << i;  // spline: ~(h/r)^2 / 12 = 8e-5
    EXPECT_NEAR(angle_diff(c.heading_rad, angle + 0.5 * kPi), 0.0, 1e-6) << "sample " << i;
    EXPECT_NEAR(c.cos_heading, std::cos(c.heading_rad), 1e-15);
    EXPECT_NEAR(c.sin_heading, std::sin(c.heading_rad), 1e-15);
    EXPECT_GT(c.heading_rad, -kPi);
    EXPECT_LE(c.heading_rad, kPi);
  }
  // Sample 0 is the first survey point.
  EXPECT_NEAR(road.sample(0).x_m, r * std::cos(0.3), 1e-12);
  EXPECT_NEAR(road.sample(0).y_m, r * std::sin(0.3), 1e-12);
}

// Pieces kilometres long (a survey with points far apart) are resampled from one sample to the next:
// the samples still lie at equal arc lengths, across the pieces' ends too. On a 2 km circle the chord
// of 0.015 m differs from its arc by 3e-14 m.
TEST(RoadCentreLine, LongPiecesAreResampledAtEqualArcLength) {
  const double r = 2000.0;
  const Road road = Road::from_points(circle_points(r, 12, true, 0.0), {}, "circle of 12 points");
  EXPECT_EQ(road.sample_count(), static_cast<std::size_t>(std::round(road.length_m() / 0.015)));
  const double spacing = road.sample_spacing_m();
  double worst = 0.0;
  for (std::size_t i = 0; i < road.sample_count(); ++i) {
    const CentreSample& a = road.sample(i);
    const CentreSample& b = road.sample((i + 1) % road.sample_count());
    worst = std::max(worst, std::abs(std::hypot(b.x_m - a.x_m, b.y_m - a.y_m) - spacing));
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_NEAR(road.sample(0).x_m, r, 1e-9);  // sample 0 is the first survey point
}

TEST(RoadCentreLine, AtInterpolatesAndWraps) {
  const double r = 60.0;
  const Road road = Road::from_points(circle_points(r, 200), {}, "circle");
  const double length = road.length_m();
  for (std::size_t i = 0; i < road.sample_count(); i += 1013) {
    const CentreSample a = road.at(static_cast<double>(i) * road.sample_spacing_m());
    EXPECT_NEAR(a.x_m, road.sample(i).x_m, 1e-9);
    EXPECT_NEAR(a.y_m, road.sample(i).y_m, 1e-9);
  }
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> any_s(-3.0 * length, 3.0 * length);
  for (int k = 0; k < 200; ++k) {
    const double s = any_s(rng);
    const CentreSample c = road.at(s);
    // On the circle, at the angle given by the arc length (the circle starts at angle 0).
    const double angle = 2.0 * kPi * s / length;
    EXPECT_NEAR(c.x_m, r * std::cos(angle), 1e-5) << "s = " << s;
    EXPECT_NEAR(c.y_m, r * std::sin(angle), 1e-5) << "s = " << s;
    EXPECT_NEAR(std::hypot(c.x_m, c.y_m), r, 1e-6);
    EXPECT_NEAR(angle_diff(c.heading_rad, angle + 0.5 * kPi), 0.0, 1e-6);
    EXPECT_NEAR(c.curvature_1pm, 1.0 / r, 2e-4 / r);
    const CentreSample same = road.at(s + length);
    EXPECT_NEAR(same.x_m, c.x_m, 1e-9);
    EXPECT_NEAR(same.y_m, c.y_m, 1e-9);
  }
}

TEST(RoadCentreLine, StadiumHeadingIsContinuous) {
  const Road road = Road::from_points(stadium_points(100.0, 40.0, 2.0), {}, "stadium");
  EXPECT_NEAR(road.length_m(), 200.0 + 80.0 * kPi, 0.05);
  // A spline through a curvature step (straight -> arc, no transition curve) overshoots it by ~15%
  // near the junction; real roads have clothoids there (the shipped test field does).
  EXPECT_GT(road.max_abs_curvature_1pm(), 1.0 / 40.0);
  EXPECT_LT(road.max_abs_curvature_1pm(), 1.2 / 40.0);
  const std::size_t n = road.sample_count();
  const double h = road.sample_spacing_m();
  double max_step = 0.0;
  for (std::size_t i = 0; i < n; ++i) {  // the seam (n-1 -> 0) included
    const CentreSample& a = road.sample(i);
    const CentreSample& b = road.sample((i + 1) % n);
    const double turn = angle_diff(b.heading_rad, a.heading_rad);
    // The heading changes by the integral of the curvature (the trapezoid rule, to ~kappa'' h^3,
    // largest at the junctions), and the curvature itself changes little from sample to sample.
    EXPECT_NEAR(turn, 0.5 * (a.curvature_1pm + b.curvature_1pm) * h, 1e-3 * road.max_abs_curvature_1pm() * h)
        << "sample " << i;
    EXPECT_LE(std::abs(b.curvature_1pm - a.curvature_1pm), 0.01 * road.max_abs_curvature_1pm())
        << "curvature jump at sample " << i;
    max_step = std::max(max_step, std::abs(turn));
  }
  EXPECT_LE(max_step, road.max_abs_curvature_1pm() * h * (1.0 + 1e-3));
  // Mid-straight the centre line is straight and mid-arc it is the arc.
  EXPECT_NEAR(road.at(0.0).heading_rad, 0.0, 1e-6);
  EXPECT_NEAR(road.at(0.0).curvature_1pm, 0.0, 1e-5);
  EXPECT_NEAR(road.at(50.0 + 20.0 * kPi).curvature_1pm, 1.0 / 40.0, 1e-5);

  // A car driving the whole loop 1 m right of the centre line, in 5 cm steps, through the hints.
  double s = 0.0;
  std::size_t hint = road.project_global(road.at(0.0).x_m, road.at(0.0).y_m).index;
  RoadProjection previous = road.project(road.at(0.0).x_m, road.at(0.0).y_m, hint);
  const double step = 0.05;
  for (int k = 1; k <= static_cast<int>(road.length_m() / step) + 40; ++k) {
    s += step;
    const CentreSample c = road.at(s);
    const RoadProjection p = road.project(c.x_m + c.sin_heading, c.y_m - c.cos_heading, previous.index);
    EXPECT_NEAR(p.lateral_m, -1.0, 1e-6) << "s = " << s;
    EXPECT_NEAR(loop_diff(p.s_m, s, road.length_m()), 0.0, 1e-6) << "s = " << s;
    EXPECT_LE(std::abs(angle_diff(p.road_heading_rad, previous.road_heading_rad)),
              road.max_abs_curvature_1pm() * step * 1.001 + 1e-9)
        << "heading jump at s = " << s;
    previous = p;
  }
}

TEST(RoadCentreLine, NarrowHairpinLoopIsNotACrossing) {
  // Two 100 m strands 5 m apart joined by R = 2.5 m hairpins: tight, close, but a valid loop.
  const Road road = Road::from_points(stadium_points(100.0, 2.5, 0.25), {}, "hairpins");
  EXPECT_NEAR(road.length_m(), 200.0 + 5.0 * kPi, 0.01);
  EXPECT_LT(road.max_abs_curvature_1pm(), 2.0 / 3.0);
  const RoadProjection p = road.project_global(0.0, 0.0);  // half-way between the strands
  EXPECT_NEAR(std::abs(p.lateral_m), 2.5, 1e-6);
}

// --- projection --------------------------------------------------------------------------------

/// Projects points scattered around a circle road and compares with the analytic circle.
void check_circle_projection(bool ccw) {
  const double r = 60.0;
  const double phase = 1.1;  // the survey (and s = 0) starts at this angle
  const Road road = Road::from_points(circle_points(r, 200, ccw, phase), {}, ccw ? "ccw" : "cw");
  const double length = road.length_m();
  std::mt19937 rng(ccw ? 11 : 12);
  std::uniform_real_distribution<double> any_angle(-kPi, kPi);
  std::uniform_real_distribution<double> any_d(-1.4, 1.4);
  for (int k = 0; k < 2000; ++k) {
    const double angle = any_angle(rng);
    const double d = any_d(rng);
    // Left of the driving direction is the centre for a counter-clockwise circle, outside for clockwise.
    const double radius = ccw ? r - d : r + d;
    const double x = radius * std::cos(angle);
    const double y = radius * std::sin(angle);
    const double expected_d = ccw ? r - std::hypot(x, y) : std::hypot(x, y) - r;
    const double turned = ccw ? angle - phase : phase - angle;  // angle travelled from the start
    const double expected_s =
        std::fmod(std::fmod(turned, 2.0 * kPi) + 2.0 * kPi, 2.0 * kPi) / (2.0 * kPi) * length;
    const double expected_heading = angle + (ccw ? 0.5 : -0.5) * kPi;

    const RoadProjection global = road.project_global(x, y);
    const std::size_t n = road.sample_count();
    const RoadProjection hinted = road.project(x, y, (global.index + n - 90) % n);
    for (const RoadProjection& p : {global, hinted}) {
      EXPECT_NEAR(p.lateral_m, expected_d, 1e-6) << "angle " << angle << ", d " << d;
      EXPECT_NEAR(loop_diff(p.s_m, expected_s, length), 0.0, 1e-6 * r) << "angle " << angle << ", d " << d;
      EXPECT_NEAR(angle_diff(p.road_heading_rad, expected_heading), 0.0, 1e-6)
          << "angle " << angle << ", d " << d;
      EXPECT_NEAR(p.curvature_1pm, (ccw ? 1.0 : -1.0) / r, 2e-4 / r);
      EXPECT_GE(p.s_m, 0.0);
      EXPECT_LT(p.s_m, length);
      EXPECT_GT(p.road_heading_rad, -kPi);
      EXPECT_LE(p.road_heading_rad, kPi);
    }
    EXPECT_EQ(hinted.index, global.index);
  }
}

TEST(RoadProjection, ExactOnCounterClockwiseCircle) {
  check_circle_projection(true);
}
TEST(RoadProjection, ExactOnClockwiseCircle) {
  check_circle_projection(false);
}

/// Walks a point at lateral offset d across the seam (s = length -> 0) in small steps through the
/// hint chain and checks that s wraps and lateral offset and heading change continuously.
void check_seam(const Road& road, double d) {
  const double length = road.length_m();
  const double step = 0.0011;  // not a multiple of the sample spacing
  double s = length - 0.5;
  const CentreSample c0 = road.at(s);
  RoadProjection previous = road.project_global(c0.x_m - d * c0.sin_heading, c0.y_m + d * c0.cos_heading);
  bool wrapped = false;
  for (int k = 0; k < 1000; ++k) {
    s += step;
    const CentreSample c = road.at(s);
    const RoadProjection p =
        road.project(c.x_m - d * c.sin_heading, c.y_m + d * c.cos_heading, previous.index);
    const double expected_s = s >= length ? s - length : s;
    EXPECT_NEAR(p.s_m, expected_s, 1e-6) << "s = " << s;
    EXPECT_NEAR(p.lateral_m, d, 1e-6) << "s = " << s;
    EXPECT_NEAR(angle_diff(p.road_heading_rad, c.heading_rad), 0.0, 1e-6) << "s = " << s;
    EXPECT_NEAR(p.lateral_m - previous.lateral_m, 0.0, 1e-6) << "s = " << s;
    const double expected_turn = road.max_abs_curvature_1pm() * step;
    EXPECT_LE(std::abs(angle_diff(p.road_heading_rad, previous.road_heading_rad)), expected_turn + 1e-6)
        << "s = " << s;
    if (p.s_m < previous.s_m) {
      EXPECT_FALSE(wrapped) << "s wrapped twice";
      EXPECT_GT(previous.s_m, length - 2.0 * step);
      EXPECT_LT(p.s_m, 2.0 * step);
      wrapped = true;
    }
    previous = p;
  }
  EXPECT_TRUE(wrapped);
}

TEST(RoadProjection, ContinuousAcrossTheSeam) {
  check_seam(Road::from_points(circle_points(60.0, 200, true, 0.4), {}, "circle"), 0.7);
  check_seam(Road::from_points(circle_points(60.0, 200, false, 0.4), {}, "circle"), 0.7);
  check_seam(test_field(), 0.7);
  check_seam(test_field(), -0.7);
}

TEST(RoadProjection, StaleHintMatchesGlobalSearch) {
  const Road& road = test_field();
  const std::size_t n = road.sample_count();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> any_s(0.0, road.length_m());
  std::uniform_real_distribution<double> any_d(-1.5, 1.5);
  for (int k = 0; k < 500; ++k) {
    const CentreSample c = road.at(any_s(rng));
    const double d = any_d(rng);
    const double x = c.x_m - d * c.sin_heading;
    const double y = c.y_m + d * c.cos_heading;
    const RoadProjection global = road.project_global(x, y);
    EXPECT_NEAR(global.lateral_m, d, 1e-6);
    // 0.1 s at 50 km/h is ~1.39 m, ~93 samples; 1000 samples is ~15 m. Behind and ahead.
    for (const long long behind : {90LL, 93LL, 1000LL, -93LL, -1000LL}) {
      const auto hint = static_cast<std::size_t>(
          (static_cast<long long>(global.index) - behind + 3LL * static_cast<long long>(n)) %
          static_cast<long long>(n));
      const RoadProjection p = road.project(x, y, hint);
      EXPECT_NEAR(loop_diff(p.s_m, global.s_m, road.length_m()), 0.0, 1e-9) << "hint " << behind << " behind";
      EXPECT_NEAR(p.lateral_m, global.lateral_m, 1e-9) << "hint " << behind << " behind";
      EXPECT_NEAR(angle_diff(p.road_heading_rad, global.road_heading_rad), 0.0, 1e-9);
      EXPECT_EQ(p.index, global.index) << "hint " << behind << " behind";
    }
  }
}

TEST(RoadProjection, DoesNotAllocate) {
  if (!kerb::test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off (sanitizer build)";
  const Road& road = test_field();
  std::size_t hint = road.project_global(0.0, 0.3).index;
  double checksum = 0.0;
  kerb::test::AllocationGuard guard;
  for (int k = 0; k < 20000; ++k) {
    const CentreSample c = road.at(1.39 * k);
    const RoadProjection p = road.project(c.x_m - 0.5 * c.sin_heading, c.y_m + 0.5 * c.cos_heading, hint);
    hint = p.index;
    checksum += p.lateral_m;
  }
  checksum += road.project_global(10.0, 1.0).s_m;
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_NEAR(checksum, 0.5 * 20000 + 10.0, 1e-3);
}

TEST(RoadProjection, NonFinitePointGivesNaN) {
  const Road& road = test_field();
  const RoadProjection p = road.project(std::nan(""), 0.0, 12345);
  EXPECT_TRUE(std::isnan(p.s_m));
  EXPECT_TRUE(std::isnan(p.lateral_m));
  EXPECT_LT(p.index, road.sample_count());
  EXPECT_TRUE(std::isnan(road.at(INFINITY).x_m));
}

// --- the shipped test-field loop ----------------------------------------------------------------

TEST(RoadTestField, ShippedLoop) {
  const Road& road = test_field();
  EXPECT_NEAR(road.length_m(), kTestFieldLength, 0.5);
  EXPECT_NEAR(road.max_abs_curvature_1pm(), 1.0 / 70.0, 0.02 / 70.0);
  EXPECT_NEAR(road.sample_spacing_m(), 0.015, 0.01 * 0.015);
  EXPECT_EQ(road.lane_width_m(), 3.0);
  EXPECT_EQ(road.survey_points().size(), 610u);  // every 2 m of 1219.8 m, the start not repeated
  // Starts at the origin heading east on a straight.
  EXPECT_NEAR(road.sample(0).x_m, 0.0, 1e-12);
  EXPECT_NEAR(road.sample(0).y_m, 0.0, 1e-12);
  EXPECT_NEAR(road.sample(0).heading_rad, 0.0, 1e-4);
  EXPECT_NEAR(road.at(50.0).curvature_1pm, 0.0, 1e-4);
  // Mid-way through the first turn's R = 70 m arc: 340 m to the turn, its 50 m clothoid, half the
  // (70 pi - 50) m arc.
  EXPECT_NEAR(road.at(340.0 + 50.0 + 0.5 * (70.0 * kPi - 50.0)).curvature_1pm, 1.0 / 70.0, 0.01 / 70.0);
  // Half-way round (after the first turn) it heads west.
  EXPECT_NEAR(std::abs(road.at(0.5 * kTestFieldLength).heading_rad), kPi, 1e-3);
}

// --- bad input -----------------------------------------------------------------------------------

TEST(RoadErrors, MissingFile) {
  const std::string path = data_file("no_such_road.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "': cannot open: ", "No such file or directory"});
}

TEST(RoadErrors, UnreadableFile) {
  // A directory opens (fopen succeeds on Linux) but cannot be read.
  const std::string path = std::string(KERB_TEST_DATA_DIR) + "/roads";
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "': cannot read: ", "Is a directory"});
}

TEST(RoadErrors, FieldIsNotANumber) {
  const std::string path = data_file("not_a_number.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "', line 6: field 2 ('abc') is not a number"});
}

TEST(RoadErrors, WrongFieldCount) {
  const std::string path = data_file("wrong_field_count.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "', line 4: expected 2 fields (x,y), found 3"});
}

TEST(RoadErrors, NonFiniteValue) {
  const std::string path = data_file("non_finite.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "', line 4: field 2 ('nan') is not finite"});
  expect_road_error(
      [] {
        Road::from_points({{0, 0}, {1, 0}, {1, INFINITY}, {0, 1}}, {}, "pts");
      },
      {"road 'pts': point 2 (counting from 0) is not finite"});
}

TEST(RoadErrors, TooFewPoints) {
  const std::string path = data_file("too_few_points.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "': needs at least 3 points, got 2"});
  expect_road_error(
      [] {
        Road::from_points({{0, 0}, {1, 0}, {0, 0}}, {}, "pts");
      },
      {"road 'pts': needs at least 3 points, got 2", "repeats the first"});
  expect_road_error([] { Road::from_points({}, {}, "pts"); }, {"needs at least 3 points, got 0"});
}

TEST(RoadErrors, RepeatedConsecutivePoint) {
  const std::string path = data_file("repeated_point.csv");
  expect_road_error([&] { Road::load_csv(path); },
                    {"road file '" + path + "', line 5: point (10, 0) repeats the previous point (line 3)"});
  expect_road_error(
      [] {
        Road::from_points({{0, 0}, {10, 0}, {10, 0}, {10, 10}, {0, 10}}, {}, "pts");
      },
      {"road 'pts': point 2 (counting from 0) repeats point 1"});
  expect_road_error(
      [] {
        Road::from_points({{0, 0}, {10, 0}, {10, 10}, {0, 10}, {0, 0}, {0, 0}}, {}, "pts");
      },
      {"road 'pts': the last two points repeat the first: (0, 0)"});
}

TEST(RoadErrors, NotClosed) {
  const std::string path = data_file("open_polyline.csv");
  expect_road_error(
      [&] { Road::load_csv(path); },
      {"road file '" + path + "': not closed: the last point (50.0000, 0.0000) is 50.0000 m from the first",
       "within 1.5 x its longest point spacing (10.0000 m)"});
  std::vector<SurveyPoint> half_circle;
  for (int i = 0; i <= 50; ++i)
    half_circle.push_back({50.0 * std::cos(kPi * i / 50), 50.0 * std::sin(kPi * i / 50)});
  expect_road_error([&] { Road::from_points(half_circle, {}, "half"); },
                    {"road 'half': not closed", "is 100.0000 m from the first"});
}

TEST(RoadErrors, CrossesItself) {
  // A figure-eight (lemniscate of Gerono, x = a cos t, y = a sin t cos t): crosses at the origin at
  // t = pi/2 and 3 pi/2, a quarter and three quarters of the way round.
  std::vector<SurveyPoint> eight;
  for (int i = 0; i < 240; ++i) {
    const double t = 2.0 * kPi * i / 240;
    eight.push_back({50.0 * std::cos(t), 50.0 * std::sin(t) * std::cos(t)});
  }
  const std::string message = road_error([&] { Road::from_points(eight, {}, "eight"); });
  EXPECT_NE(message.find("road 'eight': centre line crosses itself near ("), std::string::npos) << message;
  double x = 0, y = 0, s_a = 0, s_b = 0;
  ASSERT_EQ(std::sscanf(message.c_str(),
                        "road 'eight': centre line crosses itself near (%lf, %lf) (s = %lf m and s = %lf m)",
                        &x, &y, &s_a, &s_b),
            4)
      << message;
  EXPECT_EQ(message.find("-0.00"), std::string::npos) << message;
  EXPECT_NEAR(x, 0.0, 0.02);
  EXPECT_NEAR(y, 0.0, 0.02);
  // The loop's length, for where the crossing should be: the spline is close to the lemniscate.
  double length = 0.0;
  for (int i = 0; i < 100000; ++i) {
    const double t0 = 2.0 * kPi * i / 100000, t1 = 2.0 * kPi * (i + 1) / 100000;
    length += std::hypot(50.0 * (std::cos(t1) - std::cos(t0)),
                         50.0 * (std::sin(t1) * std::cos(t1) - std::sin(t0) * std::cos(t0)));
  }
  EXPECT_NEAR(s_a, 0.25 * length, 0.05);
  EXPECT_NEAR(s_b, 0.75 * length, 0.05);
}

TEST(RoadErrors, CurveTooTight) {
  expect_road_error([] { Road::from_points(circle_points(1.0, 40), {}, "tiny"); },
                    {"road 'tiny': curve too tight at s = ", " m: radius 0.99",
                     " m is below half the lane width (1.5 m), so the lane edge would fold over"});
  // Points on a line, out and back: "closed", but the spline stops and turns back (a cusp).
  expect_road_error(
      [] {
        Road::from_points({{0, 0}, {10, 0}, {20, 0}, {10, 0.0}}, {}, "flat");
      },
      {"road 'flat': curve too tight at s = "});
  // The same circle is fine for a 1.9 m lane.
  EXPECT_NO_THROW(
      Road::from_points(circle_points(1.0, 40), {.lane_width_m = 1.9, .sample_spacing_m = 0.015}, "tiny"));
}

TEST(RoadErrors, BadOptions) {
  expect_road_error([] { Road::from_points(circle_points(60.0, 200), {.lane_width_m = 0.0}, "c"); },
                    {"road 'c': option lane_width_m must be a finite number > 0, got 0"});
  expect_road_error(
      [] {
        Road::from_points(circle_points(60.0, 200), {.lane_width_m = 3.0, .sample_spacing_m = NAN}, "c");
      },
      {"road 'c': option sample_spacing_m must be a finite number > 0, got nan"});
  expect_road_error(
      [] {
        Road::from_points(circle_points(60.0, 200), {.lane_width_m = 3.0, .sample_spacing_m = 1e-9}, "c");
      },
      {"road 'c': a 377.0 m loop at sample_spacing_m = 1e-09 needs"});
  expect_road_error([&] { Road::load_csv(test_field_path(), {.lane_width_m = -1.0}); },
                    {"road file '" + test_field_path() + "': option lane_width_m"});
}

TEST(RoadCsv, AcceptsHeaderCommentsWhitespaceAndClosingPoint) {
  const Road road =
      Road::load_csv(data_file("good_small.csv"), {.lane_width_m = 3.0, .sample_spacing_m = 0.05});
  EXPECT_EQ(road.survey_points().size(), 40u);  // the closing duplicate dropped
  EXPECT_NEAR(road.length_m(), 2.0 * kPi * 20.0, 1e-3);
  EXPECT_NEAR(road.max_abs_curvature_1pm(), 1.0 / 20.0, 1e-2 / 20.0);  // 40 points: the spline is ~0.2% off
  EXPECT_NEAR(road.sample_spacing_m(), 0.05, 0.0005);
}

// --- angles ---------------------------------------------------------------------------------------

TEST(RoadWrapAngle, WrapsToHalfOpenInterval) {
  EXPECT_EQ(wrap_angle(0.0), 0.0);
  EXPECT_EQ(wrap_angle(1.0), 1.0);
  EXPECT_EQ(wrap_angle(kPi), kPi);
  EXPECT_EQ(wrap_angle(-kPi), kPi);
  EXPECT_EQ(wrap_angle(3.0 * kPi), kPi);
  EXPECT_EQ(wrap_angle(-3.0 * kPi), kPi);
  EXPECT_EQ(wrap_angle(2.0 * kPi), 0.0);
  EXPECT_DOUBLE_EQ(wrap_angle(kPi + 0.5), 0.5 - kPi);
  EXPECT_DOUBLE_EQ(wrap_angle(-kPi - 0.5), kPi - 0.5);
  std::mt19937 rng(5);
  for (const double scale : {4.0, 100.0, 1e6}) {
    std::uniform_real_distribution<double> any(-scale, scale);
    for (int k = 0; k < 1000; ++k) {
      const double a = any(rng);
      const double w = wrap_angle(a);
      EXPECT_GT(w, -kPi);
      EXPECT_LE(w, kPi);
      EXPECT_NEAR(std::sin(w), std::sin(a), 1e-9);
      EXPECT_NEAR(std::cos(w), std::cos(a), 1e-9);
    }
  }
}

}  // namespace
}  // namespace kerb::sim
