#include "kerb/sim/config.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace kerb::sim {
namespace {

using testing::HasSubstr;
using testing::ThrowsMessage;

TEST(Config, ReadsTypedValuesFromNestedTables) {
  Config c =
      Config::parse("top = \"x\"\n[env]\nspeed_kmh = 50\nratio = 0.5\nflag = true\n", "t.toml", "/base");
  EXPECT_EQ(c.get_string("top", ""), "x");
  EXPECT_DOUBLE_EQ(c.get_double("env.speed_kmh", 0, 0, 100), 50.0);  // an integer is a number
  EXPECT_DOUBLE_EQ(c.get_double("env.ratio", 0, 0, 1), 0.5);
  EXPECT_TRUE(c.get_bool("env.flag", false));
  EXPECT_DOUBLE_EQ(c.get_double("env.absent", 7.0, 0, 10), 7.0);
  c.check_all_used();
}

// The run's record holds every key read, those that fell back to their defaults included, of every type.
TEST(Config, TheRecordHoldsEveryDefaultThatWasRead) {
  Config c = Config::parse("[env]\nspeed_kmh = 50\n", "t.toml", "/base");
  c.get_double("env.speed_kmh", 0, 0, 100);
  EXPECT_EQ(c.get_int("train.epochs", 100, 1, 1000), 100);
  c.get_double("train.gamma", 0.95, 0, 1);
  c.get_bool("train.flag", true);
  c.get_string("train.name", "ppo");
  const std::string record = c.to_toml();
  for (const char* line : {"speed_kmh = 50", "epochs = 100", "gamma = 0.95", "flag = true", "name = \"ppo\""}) {
    EXPECT_THAT(record, HasSubstr(line));
  }
  // Read back, the record gives the same values.
  Config again = Config::parse(record, "config.toml", "/base");
  EXPECT_EQ(again.get_int("train.epochs", 1, 1, 1000), 100);
}

TEST(Config, OverridesWinAndParseTomlLiterals) {
  Config c = Config::parse("[env]\nspeed_kmh = 50\nname = \"a\"\n", "t.toml", "/base");
  c.set_override("env.speed_kmh=60");
  c.set_override("env.name=plain words");
  EXPECT_DOUBLE_EQ(c.get_double("env.speed_kmh", 0, 0, 100), 60.0);
  EXPECT_EQ(c.get_string("env.name", ""), "plain words");
  EXPECT_THAT([&] { c.set_override("novalue"); },
              ThrowsMessage<ConfigError>(HasSubstr("expected key=value")));
}

TEST(Config, UnknownKeysAreErrorsNamingFileAndKey) {
  Config c = Config::parse("[env]\nsped_kmh = 50\n", "preset.toml", "/base");
  c.set_override("env.typo=1");
  c.get_double("env.speed_kmh", 50, 0, 100);
  EXPECT_THAT([&] { c.check_all_used(); },
              ThrowsMessage<ConfigError>(testing::AllOf(
                  HasSubstr("config file 'preset.toml': key 'env.sped_kmh'"), HasSubstr("--set env.typo"))));
}

TEST(Config, BadValuesNameFileKeyAndReason) {
  Config c =
      Config::parse("[env]\nspeed_kmh = 500\nsteps = 1.5\nmode = \"x\"\nflag = 1\n", "p.toml", "/base");
  EXPECT_THAT([&] { c.get_double("env.speed_kmh", 0, 0, 100); },
              ThrowsMessage<ConfigError>(
                  HasSubstr("config file 'p.toml': key 'env.speed_kmh': 500 is out of range")));
  EXPECT_THAT([&] { c.get_int("env.steps", 0, 0, 10); },
              ThrowsMessage<ConfigError>(HasSubstr("expected an integer")));
  EXPECT_THAT(
      [&] {
        c.get_string("env.mode", "", {"a", "b"});
      },
      ThrowsMessage<ConfigError>(HasSubstr("'x' is not one of: a, b")));
  EXPECT_THAT([&] { c.get_bool("env.flag", false); },
              ThrowsMessage<ConfigError>(HasSubstr("expected true or false")));
}

TEST(Config, SyntaxErrorsNameFileAndLine) {
  EXPECT_THAT([] { Config::parse("[env]\nspeed_kmh = = 5\n", "broken.toml", "/"); },
              ThrowsMessage<ConfigError>(HasSubstr("config file 'broken.toml', line 2")));
  EXPECT_THAT([] { Config::load("/nonexistent/preset.toml"); },
              ThrowsMessage<ConfigError>(HasSubstr("config file '/nonexistent/preset.toml': cannot open")));
}

TEST(Config, RelativePathsResolveAgainstTheFilesDirectory) {
  Config c = Config::parse("road = \"../roads/r.csv\"\n", "/a/presets/p.toml", "/a/presets");
  EXPECT_EQ(c.get_path("road", ""), "/a/roads/r.csv");
}

}  // namespace
}  // namespace kerb::sim
