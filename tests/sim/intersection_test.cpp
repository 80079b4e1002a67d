// Tests of the intersection task: oriented-rectangle collisions, path geometry, the layout loader's
// errors, the environment's rewards, risks, clamps, determinism and buffers, and the baseline.
// Expected values are computed by hand here (from the layout's documented geometry), never through
// the code under test.
#include "kerb/sim/intersection.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

namespace kerb::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kArc = 5.25 * kPi / 2.0;  // the left turn's quarter circle, m

IntersectionSetup shipped() {
  Config config;
  return load_intersection(config);  // every default: the shipped layout and settings
}

OrientedRect rect(double x, double y, double heading, double length = 4.8, double width = 1.8) {
  return OrientedRect{x, y, std::cos(heading), std::sin(heading), 0.5 * length, 0.5 * width};
}

/// The axis-aligned bounding boxes overlap (the naive test the separating-axis test improves on).
bool bounding_boxes_overlap(const OrientedRect& a, const OrientedRect& b) {
  auto extent_x = [](const OrientedRect& r) {
    return r.half_length_m * std::abs(r.cos_heading) + r.half_width_m * std::abs(r.sin_heading);
  };
  auto extent_y = [](const OrientedRect& r) {
    return r.half_length_m * std::abs(r.sin_heading) + r.half_width_m * std::abs(r.cos_heading);
  };
  return std::abs(a.x_m - b.x_m) <= extent_x(a) + extent_x(b) &&
         std::abs(a.y_m - b.y_m) <= extent_y(a) + extent_y(b);
}

TEST(IntersectionCollision, TouchingRectanglesCollideAndSeparatedOnesDoNot) {
  const OrientedRect a{0.0, 0.0, 1.0, 0.0, 2.4, 0.9};
  // Nose to tail: touching at x = 2.4 (2.4 + 2.4 is exact), then 1 cm apart.
  EXPECT_TRUE(rectangles_overlap(a, OrientedRect{4.8, 0.0, 1.0, 0.0, 2.4, 0.9}));
  EXPECT_FALSE(rectangles_overlap(a, OrientedRect{4.81, 0.0, 1.0, 0.0, 2.4, 0.9}));
  // Side by side: touching at y = 0.9, then apart.
  EXPECT_TRUE(rectangles_overlap(a, OrientedRect{1.0, 1.8, 1.0, 0.0, 2.4, 0.9}));
  EXPECT_FALSE(rectangles_overlap(a, OrientedRect{1.0, 1.81, 1.0, 0.0, 2.4, 0.9}));
  // Symmetric in its arguments.
  EXPECT_TRUE(rectangles_overlap(OrientedRect{4.8, 0.0, 1.0, 0.0, 2.4, 0.9}, a));
}

TEST(IntersectionCollision, RotatedRectanglesUseTheirOwnAxes) {
  // Two cars at 45 degrees side by side, 2.0 m apart centre to centre across their heading (0.2 m of
  // gap): their bounding boxes overlap widely, the cars do not.
  const double h = kPi / 4;
  const double nx = -std::sin(h), ny = std::cos(h);
  const OrientedRect a = rect(0.0, 0.0, h), apart = rect(2.0 * nx, 2.0 * ny, h);
  EXPECT_TRUE(bounding_boxes_overlap(a, apart));
  EXPECT_FALSE(rectangles_overlap(a, apart));
  const OrientedRect close = rect(1.7 * nx, 1.7 * ny, h);  // 0.1 m of overlap
  EXPECT_TRUE(rectangles_overlap(a, close));
  // A T-bone: a car crossing at 90 degrees, its side 2.4 + 0.9 m from the other's centre.
  const OrientedRect straight = rect(0.0, 0.0, 0.0);
  EXPECT_TRUE(rectangles_overlap(straight, rect(3.29, 0.0, kPi / 2)));
  EXPECT_FALSE(rectangles_overlap(straight, rect(3.31, 0.0, kPi / 2)));
  // A corner of a car at 30 degrees reaching past the other's side: the other's edge normal alone does
  // not separate them, the rotated car's own axis must be tried too.
  const OrientedRect tilted = rect(0.0, 3.0, kPi / 6);
  // Its lowest corner: centre - half length along the heading - half width across it.
  const double corner_y = 3.0 - 2.4 * std::sin(kPi / 6) - 0.9 * std::cos(kPi / 6);  // 1.02 m
  EXPECT_GT(corner_y, 0.9);
  EXPECT_FALSE(rectangles_overlap(straight, tilted));
  EXPECT_TRUE(rectangles_overlap(straight, rect(0.0, 3.0 - (corner_y - 0.9) - 0.01, kPi / 6)));
}

TEST(IntersectionLayout, ShippedPathsHaveTheDocumentedGeometry) {
  const auto setup = shipped();
  const IntersectionLayout& layout = *setup.layout;
  ASSERT_EQ(layout.paths.size(), 3u);
  EXPECT_DOUBLE_EQ(layout.lane_width_m, 3.5);
  EXPECT_EQ(layout.roads.size(), 2u);
  const IntersectionPath &p1 = layout.paths[0], &p2 = layout.paths[1], &p3 = layout.paths[2];
  EXPECT_DOUBLE_EQ(p1.length_m(), 120.0);
  EXPECT_DOUBLE_EQ(p2.length_m(), 120.0);
  EXPECT_NEAR(p3.length_m(), 113.0 + kArc, 1e-12);
  EXPECT_DOUBLE_EQ(p1.middle_s_m(), 60.0);
  EXPECT_NEAR(p3.middle_s_m(), 56.5 + kArc / 2, 1e-5);  // the arc's midpoint (5 decimals in the file)

  auto expect_pose = [](const IntersectionPath& p, double s, double x, double y, double heading) {
    const PathPose q = p.at(s);
    EXPECT_NEAR(q.x_m, x, 1e-9) << p.name() << " s " << s;
    EXPECT_NEAR(q.y_m, y, 1e-9) << p.name() << " s " << s;
    EXPECT_NEAR(q.cos_heading, std::cos(heading), 1e-12) << p.name() << " s " << s;
    EXPECT_NEAR(q.sin_heading, std::sin(heading), 1e-12) << p.name() << " s " << s;
    EXPECT_NEAR(std::remainder(q.heading_rad - heading, 2 * kPi), 0.0, 1e-12) << p.name() << " s " << s;
  };
  expect_pose(p1, 0.0, -60.0, -1.75, 0.0);
  expect_pose(p1, 60.0, 0.0, -1.75, 0.0);
  expect_pose(p1, 120.0, 60.0, -1.75, 0.0);
  expect_pose(p1, -10.0, -70.0, -1.75, 0.0);  // beyond the start: along its tangent
  expect_pose(p2, 25.0, 1.75, -35.0, kPi / 2);
  // The left turn: in along y = 1.75 heading west, a quarter circle about (3.5, -3.5), out along x = -1.75.
  expect_pose(p3, 0.0, 60.0, 1.75, kPi);
  expect_pose(p3, 56.5, 3.5, 1.75, kPi);
  for (const double phi : {0.1, kPi / 6, kPi / 4, 1.2, kPi / 2}) {
    expect_pose(p3, 56.5 + 5.25 * phi, 3.5 + 5.25 * std::cos(kPi / 2 + phi),
                -3.5 + 5.25 * std::sin(kPi / 2 + phi), kPi + phi);
  }
  expect_pose(p3, 56.5 + kArc + 20.0, -1.75, -23.5, 1.5 * kPi);
  expect_pose(p3, p3.length_m(), -1.75, -60.0, 1.5 * kPi);
  expect_pose(p3, p3.length_m() + 5.0, -1.75, -65.0, 1.5 * kPi);
  // Exits: 10 m past the crossing's centre line on the straights, y = -10 m for the turn.
  EXPECT_NEAR(p1.at(p1.exit_s_m()).x_m, 10.0, 1e-12);
  EXPECT_NEAR(p2.at(p2.exit_s_m()).y_m, 10.0, 1e-12);
  EXPECT_NEAR(p3.at(p3.exit_s_m()).y_m, -10.0, 1e-4);
}

TEST(IntersectionLayout, EveryPairOfPathsConflictsAroundItsCrossingPoint) {
  const auto setup = shipped();
  const auto zones = find_conflict_zones(*setup.layout, 4.8, 1.8);
  ASSERT_EQ(zones.size(), 3u);
  // Crossing points of the centre lines, by hand: 1x2 at (1.75, -1.75); 1x3 where the arc (centre
  // (3.5, -3.5), R 5.25) meets y = -1.75; 2x3 where it meets x = 1.75.
  const double phi13 = kPi / 2 - std::asin(1.75 / 5.25), phi23 = std::asin(1.75 / 5.25);
  const double x13 = 3.5 - 5.25 * std::cos(std::asin(1.75 / 5.25)), y23 = -3.5 + 5.25 * std::cos(phi23);
  const std::array<std::array<double, 2>, 3> crossing = {{{61.75, 58.25},                       // 1 x 2
                                                          {60.0 + x13, 56.5 + 5.25 * phi13},    // 1 x 3
                                                          {60.0 + y23, 56.5 + 5.25 * phi23}}};  // 2 x 3
  for (std::size_t k = 0; k < 3; ++k) {
    const ConflictZone& z = zones[k];
    EXPECT_TRUE(z.exists) << k;
    EXPECT_LT(z.a_enter_s_m, crossing[k][0]) << k;
    EXPECT_GT(z.a_leave_s_m, crossing[k][0]) << k;
    EXPECT_LT(z.b_enter_s_m, crossing[k][1]) << k;
    EXPECT_GT(z.b_leave_s_m, crossing[k][1]) << k;
    // A zone is a few car lengths long, never the whole approach.
    EXPECT_LT(z.a_leave_s_m - z.a_enter_s_m, 15.0) << k;
    EXPECT_LT(z.b_leave_s_m - z.b_enter_s_m, 15.0) << k;
  }
  EXPECT_EQ(zones[0].path_a, 0u);
  EXPECT_EQ(zones[0].path_b, 1u);
  EXPECT_EQ(zones[2].path_a, 1u);
  EXPECT_EQ(zones[2].path_b, 2u);
}

// ---------------------------------------------------------------------------------------------
// Layout file errors.

class LayoutFiles : public testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("kerb_intersection_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string write(const std::string& name, const std::string& text) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }

  /// A valid one-path layout with `path_body` inside the [[path]] table.
  static std::string layout(const std::string& top, const std::string& path_body) {
    return top + "\n[[path]]\n" + path_body + "\n";
  }

  void expect_error(const std::string& text, const std::vector<std::string>& needles) {
    const std::string path = write("layout.toml", text);
    try {
      load_intersection_layout(path);
      ADD_FAILURE() << "no error for:\n" << text;
    } catch (const IntersectionLayoutError& e) {
      const std::string message = e.what();
      EXPECT_THAT(message, testing::HasSubstr(path));
      for (const auto& needle : needles) EXPECT_THAT(message, testing::HasSubstr(needle)) << text;
    }
  }

  std::filesystem::path dir_;
};

const std::string kTop = "schema_version = 1\nlane_width_m = 3.5";
const std::string kStart = "name = \"p\"\nstart_x_m = 0.0\nstart_y_m = 0.0\nstart_heading_deg = 0.0\n";
const std::string kStraight = "segments = [{ kind = \"straight\", length_m = 100.0 }]\n";

TEST_F(LayoutFiles, AValidFileLoads) {
  const auto path = write("ok.toml", layout(kTop, kStart + kStraight + "middle_s_m = 50.0\nexit_s_m = 60.0"));
  const IntersectionLayout l = load_intersection_layout(path);
  ASSERT_EQ(l.paths.size(), 1u);
  EXPECT_DOUBLE_EQ(l.paths[0].length_m(), 100.0);
  EXPECT_EQ(l.source, path);
}

TEST_F(LayoutFiles, BadFilesNameTheFieldAndTheReason) {
  const std::string marks = "middle_s_m = 50.0\nexit_s_m = 60.0";
  expect_error(layout("schema_version = 1", kStart + kStraight + marks), {"lane_width_m", "missing key"});
  expect_error(layout("lane_width_m = 0.0", kStart + kStraight + marks), {"lane_width_m", "must be > 0"});
  expect_error(layout("lane_width_m = -3.5", kStart + kStraight + marks), {"lane_width_m", "must be > 0"});
  expect_error(layout("lane_width_m = \"wide\"", kStart + kStraight + marks),
               {"lane_width_m", "expected a number"});
  expect_error(layout("schema_version = 2\nlane_width_m = 3.5", kStart + kStraight + marks),
               {"schema_version"});
  expect_error(layout(kTop + "\nlanes_width_m = 3.5", kStart + kStraight + marks),
               {"lanes_width_m", "unknown key"});
  expect_error(kTop + "\n", {"path", "at least one"});
  expect_error(layout(kTop, kStart + "segments = []\n" + marks), {"path 1 ('p'): segments", "zero length"});
  expect_error(layout(kTop, kStart + "segments = [{ kind = \"straight\", length_m = 0.0 }]\n" + marks),
               {"path 1 ('p'): segment 1: length_m", "zero length"});
  expect_error(layout(kTop, kStart +
                                "segments = [{ kind = \"straight\", length_m = 10.0 }, { kind = \"arc\", "
                                "radius_m = -5.0, angle_deg = 90.0 }]\n" +
                                marks),
               {"segment 2: radius_m", "must be > 0"});
  expect_error(
      layout(kTop, kStart + "segments = [{ kind = \"arc\", radius_m = 5.0, angle_deg = 0.0 }]\n" + marks),
      {"segment 1: angle_deg", "non-zero"});
  expect_error(layout(kTop, kStart + "segments = [{ kind = \"spiral\", length_m = 5.0 }]\n" + marks),
               {"segment 1: kind", "'spiral' is not one of: straight, arc"});
  expect_error(
      layout(kTop,
             kStart + "segments = [{ kind = \"straight\", length_m = 10.0, radius_m = 3.0 }]\n" + marks),
      {"segment 1: radius_m", "unknown key"});
  expect_error(layout(kTop, kStart + kStraight + "middle_s_m = 150.0\nexit_s_m = 160.0"),
               {"middle_s_m", "outside the path"});
  expect_error(layout(kTop, kStart + kStraight + "middle_s_m = -1.0\nexit_s_m = 60.0"),
               {"middle_s_m", "outside the path"});
  expect_error(layout(kTop, kStart + kStraight + "middle_s_m = 50.0\nexit_s_m = 40.0"),
               {"exit_s_m", "after the middle"});
  expect_error(layout(kTop, kStart + kStraight + "middle_s_m = 50.0\nexit_s_m = 100.5"), {"exit_s_m"});
  expect_error(layout(kTop, kStart + kStraight + "exit_s_m = 60.0"),
               {"path 1 ('p'): middle_s_m", "missing key"});
  expect_error(layout(kTop, "name = \"p\"\nstart_x_m = 0.0\nstart_heading_deg = 0.0\n" + kStraight + marks),
               {"start_y_m", "missing key"});
  expect_error(layout(kTop, kStart + kStraight + marks + "\nmiddle_m = 3.0"), {"middle_m", "unknown key"});
  expect_error(kTop + "\n[[path]\nname = 1\n", {"line 3"});  // a TOML syntax error: file and line
}

TEST_F(LayoutFiles, MissingFileNamesIt) {
  EXPECT_THAT(
      [] { load_intersection_layout("/nonexistent/crossing.toml"); },
      testing::ThrowsMessage<IntersectionLayoutError>(testing::HasSubstr("/nonexistent/crossing.toml")));
}

TEST_F(LayoutFiles, TheEnvNeedsExactlyThreePaths) {
  const auto path =
      write("one.toml", layout(kTop, kStart + kStraight + "middle_s_m = 50.0\nexit_s_m = 60.0"));
  Config config;
  config.set_override("env.layout=\"" + path + "\"");
  EXPECT_THAT([&] { load_intersection(config); },
              testing::ThrowsMessage<ConfigError>(testing::HasSubstr("exactly 3")));
}

TEST(IntersectionConfig, BadValuesNameTheKey) {
  auto expect_error = [](const std::string& assignment, const std::string& needle) {
    Config config;
    config.set_override(assignment);
    EXPECT_THAT([&] { load_intersection(config); },
                testing::ThrowsMessage<std::runtime_error>(testing::HasSubstr(needle)))
        << assignment;
  };
  expect_error("env.speed_min_mps=0", "env.speed_min_mps");
  expect_error("env.speed_max_mps=5", "env.speed_max_mps");
  expect_error("env.control_period_s=\"fast\"", "expected a number");
  expect_error("env.max_episode_steps=2.5", "expected an integer");
  expect_error("env.start_distance_max_m=100", "env.start_distance_max_m");
  expect_error("env.start_distance_min_m=-20", "env.start_distance_min_m");
  expect_error("env.start_distance_min_m=55", "env.start_distance_max_m");  // min above max
  expect_error("env.start_speed_max_mps=15", "env.start_speed_max_mps");
  expect_error("env.collision_checks_per_step=0", "env.collision_checks_per_step");
  expect_error("env.action_repeat=0", "env.action_repeat");
  expect_error("env.near_miss_margin_m=-1", "env.near_miss_margin_m");
  expect_error("env.near_miss_risk=1", "env.near_miss_risk");  // with no margin
  expect_error("env.observation_conflict_gap_scale_s=-1", "env.observation_conflict_gap_scale_s");
  expect_error("env.layout=/nonexistent/crossing.toml", "/nonexistent/crossing.toml");
}

TEST(IntersectionConfig, EnvSectionFileLoadsWithEveryKeyUsed) {
  Config config = Config::load(assets_dir() + "/intersections/env_section.toml");
  const IntersectionSetup setup = load_intersection(config);
  load_intersection_baseline(config);
  EXPECT_NO_THROW(config.check_all_used());
  const IntersectionConfig defaults;
  EXPECT_EQ(setup.env.start_distance_min_m, defaults.start_distance_min_m);
  EXPECT_EQ(setup.env.start_speed_max_mps, defaults.start_speed_max_mps);
  EXPECT_EQ(setup.layout->paths.size(), 3u);
}

// ---------------------------------------------------------------------------------------------
// The environment.

TEST(IntersectionEnv, SpecIsThePapers) {
  const IntersectionEnv env(shipped());
  const EnvSpec& spec = env.spec();
  EXPECT_EQ(spec.name, "intersection");
  EXPECT_EQ(spec.observation_dim(), 6u);
  EXPECT_EQ(spec.action_dim(), 3u);
  EXPECT_EQ(spec.risk_dim(), 1u);
  EXPECT_EQ(spec.metric_names, (std::vector<std::string>{"collision", "success", "vehicles_passed"}));
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(spec.action_low[i], -3.0);
    EXPECT_EQ(spec.action_high[i], 3.0);
  }
  EXPECT_EQ(spec.observation_names[0], "l_1_m_over_50");
  EXPECT_EQ(spec.observation_names[1], "v_1_mps_minus_10_over_4");
  EXPECT_DOUBLE_EQ(spec.control_period_s, 0.1);
}

TEST(IntersectionEnv, ObservationIsTheScaledDistanceToTheMiddleAndSpeed) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  env.reset_to({30.0, 20.0, 10.0}, {6.0, 10.0, 14.0}, obs);
  EXPECT_DOUBLE_EQ(obs[0], 30.0 / 50.0);
  EXPECT_DOUBLE_EQ(obs[1], (6.0 - 10.0) / 4.0);
  EXPECT_DOUBLE_EQ(obs[2], 20.0 / 50.0);
  EXPECT_DOUBLE_EQ(obs[3], 0.0);
  EXPECT_NEAR(obs[4], 10.0 / 50.0, 1e-15);
  EXPECT_DOUBLE_EQ(obs[5], 1.0);
  EXPECT_DOUBLE_EQ(env.pose(0).x_m, -30.0);  // l = 30 m before the middle point (0, -1.75)
  EXPECT_DOUBLE_EQ(env.distance_to_middle_m(1), 20.0);
}

IntersectionSetup with_gaps(double scale_s) {
  IntersectionSetup setup = shipped();
  setup.env.observation_conflict_gap_scale_s = scale_s;
  return setup;
}

TEST(IntersectionEnv, ConflictGapsAreTheTimesOfEachOrderAtConstantSpeed) {
  IntersectionEnv env(with_gaps(5.0));
  const auto zones = find_conflict_zones(env.layout(), 4.8, 1.8);
  ASSERT_EQ(env.spec().observation_dim(), 12u);  // 6 + 2 gaps for each of the three zones
  EXPECT_EQ(env.spec().observation_names[6], "gap_1_then_2_s_over_5");
  EXPECT_EQ(env.spec().observation_names[7], "gap_2_then_1_s_over_5");
  EXPECT_EQ(env.spec().observation_names[11], "gap_3_then_2_s_over_5");
  std::vector<double> obs(12);
  const std::array<double, 3> l = {30.0, 20.0, 10.0}, v = {6.0, 10.0, 14.0};
  env.reset_to(l, v, obs);
  EXPECT_DOUBLE_EQ(obs[0], 30.0 / 50.0);  // positions and speeds come first, unchanged
  EXPECT_DOUBLE_EQ(obs[5], 1.0);
  for (std::size_t k = 0; k < 3; ++k) {
    const ConflictZone& z = zones[k];
    const double sa = env.layout().paths[z.path_a].middle_s_m() - l[z.path_a];
    const double sb = env.layout().paths[z.path_b].middle_s_m() - l[z.path_b];
    // Every vehicle is still before its zones here, so no time is clamped at 0.
    ASSERT_LT(sa, z.a_enter_s_m);
    ASSERT_LT(sb, z.b_enter_s_m);
    const double a_enter = (z.a_enter_s_m - sa) / v[z.path_a], a_leave = (z.a_leave_s_m - sa) / v[z.path_a];
    const double b_enter = (z.b_enter_s_m - sb) / v[z.path_b], b_leave = (z.b_leave_s_m - sb) / v[z.path_b];
    EXPECT_NEAR(obs[6 + 2 * k], (b_enter - a_leave) / 5.0, 1e-12) << k;
    EXPECT_NEAR(obs[7 + 2 * k], (a_enter - b_leave) / 5.0, 1e-12) << k;
  }
  // Past its zones a vehicle's times are 0: the order is decided and its gap is the other's time to it.
  env.reset_to({-10.0, 20.0, 40.0}, {10.0, 10.0, 10.0}, obs);
  const double sb = env.layout().paths[1].middle_s_m() - 20.0;
  EXPECT_NEAR(obs[6], (zones[0].b_enter_s_m - sb) / 10.0 / 5.0, 1e-12);
  EXPECT_NEAR(obs[7], -(zones[0].b_leave_s_m - sb) / 10.0 / 5.0, 1e-12);
  // Off by default: the paper's six entries, and a buffer of 12 is refused.
  IntersectionEnv plain(shipped());
  EXPECT_EQ(plain.spec().observation_dim(), 6u);
  EXPECT_THROW(plain.reset_to(l, v, obs), std::invalid_argument);
}

TEST(IntersectionEnv, AConstantSpeedCollisionAlwaysHasAPairWithBothGapsNegative) {
  // The zones are conservative, so an order whose gap is >= 0 clears its zone at constant speeds: a
  // collision at constant speeds needs a pair whose two orders both fail. Checked on random starts,
  // and the gaps must not flag every start either.
  IntersectionEnv env(with_gaps(1.0));
  std::vector<double> obs(12);
  std::array<double, 1> risk{};
  const std::array<double, 3> zero{};
  int collisions = 0, flagged = 0, flagged_without_collision = 0;
  constexpr int kStarts = 2000;
  for (int k = 0; k < kStarts; ++k) {
    env.reset(1000 + k, obs);
    bool conflict = false;
    for (std::size_t z = 0; z < 3; ++z) conflict |= std::max(obs[6 + 2 * z], obs[7 + 2 * z]) < 0.0;
    StepResult r;
    do r = env.step(zero, obs, risk);
    while (!r.terminated && !r.truncated);
    collisions += env.info().collision;
    flagged += conflict;
    flagged_without_collision += conflict && !env.info().collision;
    if (env.info().collision) {
      EXPECT_TRUE(conflict) << "start " << k;
    }
  }
  EXPECT_GE(collisions, kStarts / 3);               // constant speed collides in about 60% of starts
  EXPECT_LT(flagged, kStarts - kStarts / 10);        // not every start looks like a conflict
  EXPECT_LT(flagged_without_collision, kStarts / 5);  // and the zones are not much wider than the bodies
  std::printf("  %d starts: %d collide at constant speed, %d have a pair with both gaps < 0 (%d of them no collision)\n",
              kStarts, collisions, flagged, flagged_without_collision);
}

/// First step (1-based) at whose end a vehicle at constant speed v has covered more than d.
int passing_step(double d, double v) {
  return static_cast<int>(std::floor(d / (v * 0.1))) + 1;
}

TEST(IntersectionEnv, AllPassGivesTenPerPassMinusOnePerStepAndTheSuccessBonus) {
  const auto setup = shipped();
  IntersectionEnv env(setup);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  // Arrivals far apart in time: vehicle 1 is through before vehicle 3 arrives, which is through before
  // vehicle 2 arrives (checked: they never collide).
  const std::array<double, 3> l = {6.0, 40.0, 25.0}, v = {14.0, 6.0, 10.0};
  env.reset_to(l, v, obs);
  std::array<int, 3> expected_step{};
  for (std::size_t i = 0; i < 3; ++i) {
    const IntersectionPath& p = setup.layout->paths[i];
    expected_step[i] = passing_step(l[i] + p.exit_s_m() - p.middle_s_m(), v[i]);
  }
  EXPECT_EQ(expected_step[0], 12);  // 16 m at 14 m/s
  EXPECT_EQ(expected_step[2], 36);  // 35.6 m at 10 m/s
  EXPECT_EQ(expected_step[1], 84);  // 50 m at 6 m/s
  const std::array<double, 3> zero{};
  double total = 0.0;
  int passed = 0;
  for (int k = 1; k <= 200; ++k) {
    const StepResult r = env.step(zero, obs, risk);
    ASSERT_EQ(r.status, StepStatus::kOk);
    EXPECT_EQ(risk[0], 0.0) << k;
    int passes = 0;
    for (std::size_t i = 0; i < 3; ++i) passes += expected_step[i] == k ? 1 : 0;
    passed += passes;
    EXPECT_EQ(env.info().passed_this_step, passes) << k;
    EXPECT_EQ(env.info().vehicles_passed, passed) << k;
    const bool success = passed == 3;
    EXPECT_DOUBLE_EQ(r.reward, -1.0 + 10.0 * passes + (success ? 10.0 : 0.0)) << k;
    total += r.reward;
    std::array<double, 3> metrics{};
    env.task_metrics(metrics);
    EXPECT_EQ(metrics[0], 0.0);
    EXPECT_EQ(metrics[1], success ? 1.0 : 0.0);
    EXPECT_EQ(metrics[2], static_cast<double>(passed));
    if (k == expected_step[0]) {  // a passed vehicle is frozen at its exit
      EXPECT_DOUBLE_EQ(obs[0],
                       (setup.layout->paths[0].middle_s_m() - setup.layout->paths[0].exit_s_m()) / 50.0);
    }
    if (success) {
      EXPECT_TRUE(r.terminated);
      EXPECT_FALSE(r.truncated);
      EXPECT_TRUE(env.info().success);
      EXPECT_EQ(k, 84);
      break;
    }
    EXPECT_FALSE(r.terminated) << k;
    EXPECT_FALSE(r.truncated) << k;
  }
  EXPECT_DOUBLE_EQ(total, 3 * 10.0 + 10.0 - 84.0);
}

TEST(IntersectionEnv, PassedVehicleIsFrozenAndItsActionIgnored) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset_to({-9.0, 50.0, 50.0}, {14.0, 6.0, 6.0}, obs);  // vehicle 1 passes in the first step
  const std::array<double, 3> act = {-3.0, 0.0, 0.0};
  env.step(act, obs, risk);
  ASSERT_TRUE(env.state().passed[0]);
  const double l1 = obs[0], v1 = obs[1];
  EXPECT_DOUBLE_EQ(l1, -10.0 / 50.0);
  for (int k = 0; k < 5; ++k) {
    env.step(act, obs, risk);
    EXPECT_EQ(obs[0], l1);
    EXPECT_EQ(obs[1], v1);
    EXPECT_EQ(env.info().accel_mps2[0], 0.0);
  }
}

TEST(IntersectionEnv, CollisionGivesRiskFiftyAndTerminates) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  // Vehicles 1 and 2 equally far from their middle points at the same speed: they meet at the
  // crossing point (1.75, -1.75). Vehicle 3 starts at the far end of its path.
  env.reset_to({12.0, 12.0, 60.0}, {10.0, 10.0, 6.0}, obs);
  const std::array<double, 3> zero{};
  for (int k = 1; k <= 50; ++k) {
    const StepResult r = env.step(zero, obs, risk);
    if (r.terminated) {
      EXPECT_EQ(risk[0], 50.0);
      EXPECT_FALSE(r.truncated);
      EXPECT_TRUE(env.info().collision);
      EXPECT_FALSE(env.info().success);
      EXPECT_EQ(env.info().collided_a, 0);
      EXPECT_EQ(env.info().collided_b, 1);
      EXPECT_DOUBLE_EQ(r.reward, -1.0);
      std::array<double, 3> metrics{};
      env.task_metrics(metrics);
      EXPECT_EQ(metrics[0], 1.0);
      EXPECT_EQ(metrics[1], 0.0);
      // The state is the one at the collision: the bodies overlap there.
      EXPECT_TRUE(rectangles_overlap(env.body(0), env.body(1)));
      // By hand: crossing at right angles, the bodies overlap while |x_1 - 1.75| <= 2.4 + 0.9 and
      // |y_2 + 1.75| <= 3.3, i.e. l_1 in [-5.05, 1.55] and l_2 in [-1.55, 5.05]; with l = 12 - 10 t for
      // both, first at t = 1.045 s, found by the check at t = 1.05 s (step 11, 4 checks per step),
      // where l = 1.5 m.
      EXPECT_EQ(k, 11);
      EXPECT_NEAR(env.distance_to_middle_m(0), 1.5, 1e-9);
      EXPECT_NEAR(env.distance_to_middle_m(1), 1.5, 1e-9);
      return;
    }
    EXPECT_EQ(risk[0], 0.0) << k;
    EXPECT_DOUBLE_EQ(r.reward, -1.0) << k;
  }
  ADD_FAILURE() << "no collision";
}

// Near misses (env.near_miss_margin_m): the bodies of the collision test above, grown by 1 m on every
// side, overlap while |l_1 + 1.75| <= 2.4 + 1 + 0.9 + 1 = 5.3 and |l_2 - 1.75| <= 5.3, i.e. from l = 3.55 m
// on (t = 0.845 s): the steps ending at l = 3 and 2 m (9 and 10) are near misses, step 11 the collision.
TEST(IntersectionEnv, NearMissesAddTheirRiskPerControlPeriod) {
  for (const int repeat : {1, 5}) {
    auto setup = shipped();
    setup.env.near_miss_margin_m = 1.0;
    setup.env.near_miss_risk = 2.0;
    setup.env.action_repeat = repeat;
    IntersectionEnv env(setup);
    std::array<double, 6> obs{};
    std::array<double, 1> risk{};
    env.reset_to({12.0, 12.0, 60.0}, {10.0, 10.0, 6.0}, obs);
    const std::array<double, 3> zero{};
    std::vector<double> risks;
    for (int k = 0; k < 20; ++k) {
      const StepResult r = env.step(zero, obs, risk);
      risks.push_back(risk[0]);
      if (r.terminated) break;
    }
    const std::vector<double> expected = repeat == 1 ? std::vector<double>{0, 0, 0, 0, 0, 0, 0, 0, 2, 2, 50}
                                                     : std::vector<double>{0, 4, 50};
    EXPECT_EQ(risks, expected) << repeat;
    EXPECT_TRUE(env.info().collision);
  }
  // Off by default: the same run has no risk before the collision.
  IntersectionEnv plain(shipped());
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  plain.reset_to({12.0, 12.0, 60.0}, {10.0, 10.0, 6.0}, obs);
  const std::array<double, 3> zero{};
  for (int k = 1; k <= 10; ++k) {
    plain.step(zero, obs, risk);
    EXPECT_EQ(risk[0], 0.0) << k;
    EXPECT_EQ(plain.info().near_miss_periods, 0) << k;
  }
}

TEST(IntersectionEnv, CollisionIsFoundBetweenStepEnds) {
  // A corner graze shorter than a step: vehicle 1's rear (x = 4.65 - 2.4 = 2.25 m) is still inside
  // vehicle 2's lane (right side x = 2.65 m) until t = 0.4 / 14 = 0.029 s, vehicle 2's nose
  // (y = -5.2 + 2.4 = -2.8 m) enters vehicle 1's lane (bottom y = -2.65 m) at t = 0.15 / 14 = 0.011 s.
  // At the step's end they are apart; the check at t = 0.025 s finds the contact.
  for (const int checks : {1, 4}) {
    auto setup = shipped();
    setup.env.collision_checks_per_step = checks;
    IntersectionEnv env(setup);
    std::array<double, 6> obs{};
    std::array<double, 1> risk{};
    env.reset_to({-4.65, 5.2, 60.0}, {14.0, 14.0, 6.0}, obs);
    const std::array<double, 3> zero{};
    const StepResult r = env.step(zero, obs, risk);
    EXPECT_EQ(r.terminated, checks == 4) << checks;
    EXPECT_EQ(risk[0], checks == 4 ? 50.0 : 0.0) << checks;
  }
}

TEST(IntersectionEnv, TimeLimitTruncates) {
  auto setup = shipped();
  setup.env.max_episode_steps = 5;
  IntersectionEnv env(setup);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset_to({40.0, 50.0, 60.0}, {6.0, 6.0, 6.0}, obs);
  const std::array<double, 3> zero{};
  for (int k = 1; k <= 5; ++k) {
    const StepResult r = env.step(zero, obs, risk);
    EXPECT_EQ(r.truncated, k == 5) << k;
    EXPECT_FALSE(r.terminated);
    EXPECT_DOUBLE_EQ(r.reward, -1.0);
  }
}

// One step with env.action_repeat = k is k control periods with the same action: the same states,
// the rewards summed, the spec's period and time limit in decisions; it stops early with the episode.
TEST(IntersectionEnv, ActionRepeatHoldsTheActionForThatManyControlPeriods) {
  auto setup = shipped();
  setup.env.max_episode_steps = 12;
  IntersectionEnv one(setup);
  setup.env.action_repeat = 5;
  IntersectionEnv five(setup);
  EXPECT_DOUBLE_EQ(five.spec().control_period_s, 0.5);
  EXPECT_EQ(five.spec().max_episode_steps, 3);  // ceil(12 / 5) decisions
  std::array<double, 6> obs_one{}, obs_five{};
  std::array<double, 1> risk_one{}, risk_five{};
  // Vehicle 3 alone near its exit passes inside the first decision; 1 and 2 are far and slow.
  one.reset_to({40.0, 50.0, -9.0}, {6.0, 6.0, 14.0}, obs_one);
  five.reset_to({40.0, 50.0, -9.0}, {6.0, 6.0, 14.0}, obs_five);
  const std::array<double, 3> action{2.0, -1.0, 0.0};
  for (int decision = 1; decision <= 3; ++decision) {
    double reward = 0.0;
    StepResult r1;
    for (int k = 0; k < 5; ++k) {
      r1 = one.step(action, obs_one, risk_one);
      reward += r1.reward;
      if (r1.terminated || r1.truncated) break;
    }
    const StepResult r5 = five.step(action, obs_five, risk_five);
    EXPECT_EQ(obs_five, obs_one) << decision;
    EXPECT_DOUBLE_EQ(r5.reward, reward) << decision;
    EXPECT_EQ(r5.truncated, r1.truncated) << decision;
    EXPECT_EQ(five.info().episode_step, one.info().episode_step) << decision;
    // By hand: the first decision is 5 periods of -1 and vehicle 3's pass (+10); the last one is cut
    // by the time limit after 2 periods (12 = 5 + 5 + 2) and truncates.
    if (decision == 1) {
      EXPECT_DOUBLE_EQ(r5.reward, 5.0);
      EXPECT_EQ(five.info().passed_this_step, 1);
    }
    if (decision == 3) {
      EXPECT_DOUBLE_EQ(r5.reward, -2.0);
      EXPECT_TRUE(r5.truncated);
      EXPECT_EQ(five.info().episode_step, 12);
    }
  }
  // A collision ends the decision at once: vehicles 1 and 2 meet in control period 11 (see
  // CollisionGivesRiskFiftyAndTerminates), i.e. in the third decision of five periods, after one period.
  five.reset_to({12.0, 12.0, 60.0}, {10.0, 10.0, 6.0}, obs_five);
  const std::array<double, 3> zero{};
  five.step(zero, obs_five, risk_five);
  five.step(zero, obs_five, risk_five);
  const StepResult r = five.step(zero, obs_five, risk_five);
  EXPECT_TRUE(r.terminated);
  EXPECT_EQ(risk_five[0], 50.0);
  EXPECT_EQ(five.info().episode_step, 11);
  EXPECT_DOUBLE_EQ(r.reward, -1.0);
}

TEST(IntersectionEnv, SpeedIsClampedToSixAndFourteen) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  env.reset_to({55.0, 55.0, 55.0}, {13.9, 6.1, 10.0}, obs);
  const std::array<double, 3> act = {100.0, -100.0, 0.0};  // clipped to +-3
  env.step(act, obs, risk);
  EXPECT_EQ(env.info().accel_mps2[0], 3.0);
  EXPECT_EQ(env.info().accel_mps2[1], -3.0);
  EXPECT_EQ(env.state().speed_mps[0], 14.0);
  EXPECT_EQ(env.state().speed_mps[1], 6.0);
  // Exact motion: 13.9 -> 14 in 1/30 s at 3 m/s^2, then 14 m/s for the rest of the step.
  const double t1 = 0.1 / 3.0;
  EXPECT_NEAR(55.0 - env.distance_to_middle_m(0), 13.9 * t1 + 1.5 * t1 * t1 + 14.0 * (0.1 - t1), 1e-12);
  EXPECT_NEAR(55.0 - env.distance_to_middle_m(1), 6.1 * t1 - 1.5 * t1 * t1 + 6.0 * (0.1 - t1), 1e-12);
  EXPECT_NEAR(55.0 - env.distance_to_middle_m(2), 1.0, 1e-12);
  for (int k = 0; k < 10; ++k) {
    const double before0 = env.distance_to_middle_m(0), before1 = env.distance_to_middle_m(1);
    env.step(act, obs, risk);
    EXPECT_EQ(env.state().speed_mps[0], 14.0);
    EXPECT_EQ(env.state().speed_mps[1], 6.0);
    EXPECT_NEAR(before0 - env.distance_to_middle_m(0), 1.4, 1e-12);
    EXPECT_NEAR(before1 - env.distance_to_middle_m(1), 0.6, 1e-12);
  }
  EXPECT_DOUBLE_EQ(obs[1], 1.0);
  EXPECT_DOUBLE_EQ(obs[3], -1.0);
}

TEST(IntersectionMotion, TimeToCoverInvertsTheClampedAdvance) {
  Rng rng(3);
  for (int k = 0; k < 2000; ++k) {
    const double v0 = rng.uniform(6.0, 14.0), a = rng.uniform(-3.0, 3.0), t = rng.uniform(0.0, 10.0);
    double v_end = 0.0;
    const double d = clamped_advance_m(v0, a, t, 6.0, 14.0, v_end);
    EXPECT_GE(v_end, 6.0);
    EXPECT_LE(v_end, 14.0);
    EXPECT_NEAR(clamped_time_to_cover_s(d, v0, a, 6.0, 14.0), t, 1e-9) << v0 << " " << a << " " << t;
  }
  double v_end = 0.0;
  EXPECT_DOUBLE_EQ(clamped_advance_m(10.0, 2.0, 1.0, 6.0, 14.0, v_end), 11.0);
  EXPECT_DOUBLE_EQ(v_end, 12.0);
  EXPECT_DOUBLE_EQ(clamped_advance_m(6.0, -3.0, 2.0, 6.0, 14.0, v_end), 12.0);  // at the bound already
  EXPECT_EQ(clamped_time_to_cover_s(-1.0, 10.0, 1.0, 6.0, 14.0), 0.0);
}

TEST(IntersectionEnv, RandomStartsAreInTheirRangesAndApart) {
  const auto setup = shipped();
  IntersectionEnv env(setup);
  std::array<double, 6> obs{};
  for (std::uint64_t seed = 0; seed < 300; ++seed) {
    env.reset(seed, obs);
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_GE(env.distance_to_middle_m(i), setup.env.start_distance_min_m);
      EXPECT_LE(env.distance_to_middle_m(i), setup.env.start_distance_max_m);
      EXPECT_GE(env.state().speed_mps[i], setup.env.start_speed_min_mps);
      EXPECT_LE(env.state().speed_mps[i], setup.env.start_speed_max_mps);
      for (std::size_t j = i + 1; j < 3; ++j) EXPECT_FALSE(rectangles_overlap(env.body(i), env.body(j)));
    }
  }
  // Starts that can overlap are drawn again: with every start 0 to 5 m before the middle point most
  // draws overlap, and none of the accepted ones does.
  auto close = setup;
  close.env.start_distance_min_m = 0.0;
  close.env.start_distance_max_m = 25.0;
  IntersectionEnv near(close);
  for (std::uint64_t seed = 0; seed < 300; ++seed) {
    near.reset(seed, obs);
    for (std::size_t i = 0; i < 3; ++i) {
      for (std::size_t j = i + 1; j < 3; ++j) EXPECT_FALSE(rectangles_overlap(near.body(i), near.body(j)));
    }
  }
}

TEST(IntersectionEnv, SameSeedGivesTheIdenticalTrajectory) {
  const auto setup = shipped();
  auto run = [&](std::uint64_t seed) {
    IntersectionEnv env(setup);
    Rng actions(99);
    std::array<double, 6> obs{};
    std::array<double, 1> risk{};
    env.reset(seed, obs);
    std::vector<double> trace;
    std::uint64_t episode = 0;
    for (int k = 0; k < 1000; ++k) {
      std::array<double, 3> a{};
      for (auto& x : a) x = actions.uniform(-3.0, 3.0);
      const StepResult r = env.step(a, obs, risk);
      trace.insert(trace.end(), obs.begin(), obs.end());
      trace.insert(trace.end(), {r.reward, risk[0], r.terminated ? 1.0 : 0.0});
      if (r.terminated || r.truncated) env.reset(seed + 1000 * ++episode, obs);
    }
    return trace;
  };
  EXPECT_EQ(run(5), run(5));  // bit for bit
  EXPECT_NE(run(5), run(6));
}

TEST(IntersectionEnv, NonFiniteActionIsReportedAndNeverEntersTheState) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  std::array<double, 1> risk = {42.0};
  env.reset_to({30.0, 30.0, 40.0}, {10.0, 10.0, 10.0}, obs);
  const IntersectionState before = env.state();
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    const std::array<double, 3> act = {0.0, bad, 1.0};
    const StepResult r = env.step(act, obs, risk);
    EXPECT_EQ(r.status, StepStatus::kInvalidAction);
    EXPECT_EQ(r.reward, 0.0);
    EXPECT_EQ(env.state().s_m, before.s_m);
    EXPECT_EQ(env.state().speed_mps, before.speed_mps);
    EXPECT_DOUBLE_EQ(obs[0], 30.0 / 50.0);
    EXPECT_EQ(risk[0], 0.0);
    EXPECT_EQ(env.info().episode_step, 0);
  }
}

TEST(IntersectionEnv, WrongBufferSizesAreReportedAndChangeNothing) {
  IntersectionEnv env(shipped());
  std::array<double, 7> obs{};
  obs.fill(7.0);
  std::array<double, 2> risk = {7.0, 7.0};
  env.reset_to({30.0, 30.0, 40.0}, {10.0, 10.0, 10.0}, std::span(obs).first(6));
  const IntersectionState before = env.state();
  const std::array<double, 4> a{};
  EXPECT_EQ(env.step(std::span(a).first(2), std::span(obs).first(6), std::span(risk).first(1)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.step(std::span(a).first(4), std::span(obs).first(6), std::span(risk).first(1)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.step(std::span(a).first(3), std::span(obs).first(7), std::span(risk).first(1)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.step(std::span(a).first(3), std::span(obs).first(6), std::span(risk).first(0)).status,
            StepStatus::kBadBufferSize);
  EXPECT_EQ(env.state().s_m, before.s_m);
  EXPECT_EQ(env.info().episode_step, 0);
  EXPECT_EQ(risk[0], 7.0);
  EXPECT_THROW(env.reset(1, std::span(obs).first(7)), std::invalid_argument);
  EXPECT_THROW(env.reset(1, std::span(obs).first(0)), std::invalid_argument);
}

TEST(IntersectionEnv, BadScriptedStartsAreErrors) {
  IntersectionEnv env(shipped());
  std::array<double, 6> obs{};
  EXPECT_THROW(env.reset_to({std::nan(""), 30.0, 30.0}, {10.0, 10.0, 10.0}, obs), std::invalid_argument);
  EXPECT_THROW(env.reset_to({30.0, 30.0, 30.0}, {10.0, 15.0, 10.0}, obs), std::invalid_argument);
  EXPECT_THROW(env.reset_to({30.0, 61.0, 30.0}, {10.0, 10.0, 10.0}, obs),
               std::invalid_argument);  // off the path
  EXPECT_THROW(env.reset_to({30.0, -11.0, 30.0}, {10.0, 10.0, 10.0}, obs),
               std::invalid_argument);  // past the exit
  EXPECT_THROW(env.reset_to({-1.75, 1.75, 30.0}, {10.0, 10.0, 10.0}, obs),
               std::invalid_argument);  // overlapping
}

TEST(IntersectionEnv, StepDoesNotAllocate) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  const auto setup = shipped();
  IntersectionEnv env(setup);
  const IntersectionBaseline baseline(setup);
  std::array<double, 6> obs{};
  std::array<double, 1> risk{};
  std::array<double, 3> metrics{};
  env.reset(1, obs);
  Rng rng(3);
  int ends = 0;
  const test::AllocationGuard guard;
  for (int k = 0; k < 5000; ++k) {  // collisions, successes and resets included
    std::array<double, 3> a{};
    if (k % 2 == 0) {
      for (auto& x : a) x = rng.uniform(-3.0, 3.0);
    } else {
      a = baseline.accelerations(env.state());
    }
    const StepResult r = env.step(a, obs, risk);
    env.task_metrics(metrics);
    if (r.terminated || r.truncated) {
      env.reset(static_cast<std::uint64_t>(k), obs);
      ++ends;
    }
  }
  EXPECT_EQ(guard.count(), 0u);
  EXPECT_GT(ends, 50);
}

TEST(IntersectionEnv, WorksInAVectorEnv) {
  const auto setup = shipped();
  std::vector<std::unique_ptr<Env>> envs;
  for (int i = 0; i < 3; ++i) envs.push_back(std::make_unique<IntersectionEnv>(setup));
  VectorEnv batch(std::move(envs), 4);
  const std::array<double, 9> actions{};
  int ends = 0;
  for (int t = 0; t < 300; ++t) {
    batch.step(actions);
    for (const auto& r : batch.results()) ends += r.terminated || r.truncated ? 1 : 0;
  }
  EXPECT_GT(ends, 3);
}

// ---------------------------------------------------------------------------------------------
// The baseline.

TEST(IntersectionBaseline, GivesFullThrottleWhenAloneAndZeroForPassedVehicles) {
  const auto setup = shipped();
  const IntersectionBaseline baseline(setup);
  IntersectionState st;
  st.s_m = {10.0, setup.layout->paths[1].exit_s_m(), setup.layout->paths[2].exit_s_m()};
  st.speed_mps = {8.0, 10.0, 10.0};
  st.passed = {false, true, true};
  const auto a = baseline.accelerations(st);
  EXPECT_EQ(a[0], 3.0);
  EXPECT_EQ(a[1], 0.0);
  EXPECT_EQ(a[2], 0.0);
}

}  // namespace
}  // namespace kerb::sim
