#include "kerb/sim/keys.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <stdexcept>

#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace kerb::sim {
namespace {

using testing::HasSubstr;
using testing::ThrowsMessage;

enum class Shape { kRound, kSquare };

struct Inner {
  double width_m = 2.0;
};

struct Settings {
  double rate = 0.5;
  int count = 3;
  bool on = true;
  Shape shape = Shape::kSquare;
  double speed_mps = 10.0;  // read as km/h
  Inner inner;
};

const KeyTable<Inner>& inner_keys() {
  static const KeyTable<Inner> keys = KeyTable<Inner>().real("s.width_m", &Inner::width_m, 0.1, 5.0, "m", "width");
  return keys;
}

const KeyTable<Settings>& settings_keys() {
  static const KeyTable<Settings> keys =
      KeyTable<Settings>()
          .real("s.rate", &Settings::rate, 0.0, 1.0, "", "a rate")
          .integer("s.count", &Settings::count, 1, 10, "items", "a count")
          .flag("s.on", &Settings::on, "a switch")
          .choice("s.shape", &Settings::shape,
                  std::vector<std::pair<std::string, Shape>>{{"round", Shape::kRound}, {"square", Shape::kSquare}},
                  "a shape")
          .real(
              "s.speed_kmh", [](const Settings& s) { return s.speed_mps * 3.6; },
              [](Settings& s, double kmh) { s.speed_mps = kmh / 3.6; }, 1.0, 100.0, "km/h", "a speed")
          .part(&Settings::inner, inner_keys());
  return keys;
}

// One declaration serves the loader: given keys are read with its bounds, absent ones keep the
// member's value, and each is recorded in config.toml with its doc line and unit.
TEST(KeyTable, ReadsGivenKeysKeepsDefaultsAndRecordsTheDocLines) {
  Config cfg = Config::parse("[s]\nrate = 0.25\nshape = \"round\"\nspeed_kmh = 72\nwidth_m = 3\n", "p.toml", "/");
  Settings s;
  settings_keys().read(cfg, s);
  cfg.check_all_used();
  EXPECT_EQ(s.rate, 0.25);
  EXPECT_EQ(s.count, 3);
  EXPECT_TRUE(s.on);
  EXPECT_EQ(s.shape, Shape::kRound);
  EXPECT_DOUBLE_EQ(s.speed_mps, 20.0);
  EXPECT_EQ(s.inner.width_m, 3.0);
  const std::string record = cfg.to_toml();
  EXPECT_THAT(record, HasSubstr("s.count = 3"));
  EXPECT_THAT(record, HasSubstr("# a count (items)"));
  EXPECT_THAT(record, HasSubstr("# width (m)"));
  EXPECT_THAT(record, HasSubstr("s.rate = 0.25"));
  // config.toml reads back to the same settings.
  Config again = Config::parse(record, "config.toml", "/");
  Settings t;
  settings_keys().read(again, t);
  EXPECT_EQ(t.shape, Shape::kRound);
  EXPECT_DOUBLE_EQ(t.speed_mps, s.speed_mps);
}

TEST(KeyTable, TheLoaderRefusesValuesOutOfTheDeclaredBounds) {
  for (const char* bad : {"s.rate=1.5", "s.count=0", "s.shape=oval", "s.speed_kmh=0.5", "s.width_m=9", "s.on=1"}) {
    Config cfg;
    cfg.set_override(bad);
    Settings s;
    EXPECT_THROW(settings_keys().read(cfg, s), ConfigError) << bad;
  }
}

// The same bounds check a struct built in code, naming the key; nested parts included.
TEST(KeyTable, CheckAppliesTheSameBoundsToAStructBuiltInCode) {
  Settings s;
  EXPECT_NO_THROW(settings_keys().check(s));
  s.rate = 1.5;
  EXPECT_THAT([&] { settings_keys().check(s); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("s.rate must be in [0, 1], got 1.5")));
  s.rate = std::nan("");
  EXPECT_THROW(settings_keys().check(s), std::invalid_argument);
  s = Settings{};
  s.speed_mps = 100.0;  // 360 km/h
  EXPECT_THAT([&] { settings_keys().check<ConfigError>(s); },
              ThrowsMessage<ConfigError>(HasSubstr("s.speed_kmh must be in [1, 100]")));
  s = Settings{};
  s.inner.width_m = 0.0;
  EXPECT_THAT(settings_keys().first_error(s), HasSubstr("s.width_m"));
}

TEST(KeyTable, DocsListEveryKeyWithItsDefaultRangeAndUnit) {
  const std::vector<KeyDoc> docs = settings_keys().docs();
  ASSERT_EQ(docs.size(), 6u);
  EXPECT_EQ(docs[0].name, "s.rate");
  EXPECT_EQ(docs[0].default_toml, "0.5");
  EXPECT_EQ(docs[0].range, "[0, 1]");
  EXPECT_EQ(docs[1].default_toml, "3");
  EXPECT_EQ(docs[1].unit, "items");
  EXPECT_EQ(docs[2].range, "true, false");
  EXPECT_EQ(docs[3].default_toml, "\"square\"");
  EXPECT_EQ(docs[3].range, "\"round\", \"square\"");
  EXPECT_EQ(docs[4].default_toml, "36.0");
  EXPECT_EQ(docs[5].name, "s.width_m");
  EXPECT_EQ(range_text(0.0, 1e9), "[0, 1e+09]");
}

// The shipped environments' defaults lie within their own declared bounds.
TEST(KeyTable, TheEnvironmentsDefaultsAreWithinTheirBounds) {
  EXPECT_NO_THROW(lane_keeping_keys().check(LaneKeepingConfig{}));
  EXPECT_NO_THROW(vehicle_keys().check(VehicleParams{}));
  EXPECT_NO_THROW(bullet_keys().check(BulletOptions{}));
  EXPECT_NO_THROW(road_keys().check(RoadSource{}));
  EXPECT_NO_THROW(intersection_keys().check(IntersectionConfig{}));
  EXPECT_NO_THROW(intersection_baseline_keys().check(IntersectionBaselineParams{}));
  EXPECT_NO_THROW(lane_keeping_baseline_keys().check(LaneKeepingBaseline{}));
}

}  // namespace
}  // namespace kerb::sim
