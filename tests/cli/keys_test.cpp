#include "keys.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <set>
#include <string>

#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::cli {
namespace {

// The key names of `kerb keys`' tables (the first column).
std::set<std::string> listed_keys() {
  std::set<std::string> names;
  const std::string text = keys_markdown();
  std::size_t at = 0;
  while ((at = text.find("\n| `", at)) != std::string::npos) {
    const std::size_t begin = at + 4, end = text.find('`', begin);
    names.insert(text.substr(begin, end - begin));
    at = end;
  }
  return names;
}

// Every key of every shipped preset is declared, so docs/config.md lists it.
TEST(Keys, EveryShippedPresetKeyIsListed) {
  const std::set<std::string> listed = listed_keys();
  EXPECT_GT(listed.size(), 100u);
  for (const auto& entry : std::filesystem::directory_iterator(sim::assets_dir() + "/presets")) {
    if (entry.path().extension() != ".toml") continue;
    const sim::Config preset = sim::Config::load(entry.path().string());
    const std::string record = preset.to_toml();
    std::size_t line = 0;
    while (line < record.size()) {
      const std::size_t end = record.find('\n', line);
      const std::string key = record.substr(line, record.find(" = ", line) - line);
      const bool further_limit = key.rfind("train.risk_limit_", 0) == 0;
      EXPECT_TRUE(listed.count(key) == 1 || further_limit) << entry.path() << ": " << key;
      line = end + 1;
    }
  }
}

// Once per section: a task's key is listed with that task (env.control_period_s is in both tasks').
// Every shipped preset sets every key its task's main preset sets (so that a copy of it, no longer a
// shipped preset, draws no note about defaults from kerb train).
TEST(Keys, EveryShippedPresetSetsTheKeysOfItsTasksMainPreset) {
  const std::string dir = sim::assets_dir() + "/presets/";
  auto keys_of = [](const sim::Config& preset) {
    std::set<std::string> keys;
    const std::string record = preset.to_toml();
    for (std::size_t line = 0; line < record.size(); line = record.find('\n', line) + 1)
      keys.insert(record.substr(line, record.find(" = ", line) - line));
    return keys;
  };
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".toml") continue;
    sim::Config preset = sim::Config::load(entry.path().string());
    const std::string task = preset.get_string("task", PresetHeader{}.task);
    const std::set<std::string> own = keys_of(sim::Config::load(entry.path().string()));
    for (const std::string& key : keys_of(sim::Config::load(dir + task + ".toml")))
      EXPECT_EQ(own.count(key), 1u) << entry.path() << " does not set " << key;
  }
}

TEST(Keys, EachKeyIsListedOncePerSection) {
  const std::string text = keys_markdown();
  std::size_t begin = text.find("\n## ");
  ASSERT_NE(begin, std::string::npos);
  while (begin != std::string::npos) {
    const std::size_t end = text.find("\n## ", begin + 1);
    const std::string section = text.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
    for (const std::string& name : listed_keys()) {
      const std::string cell = "\n| `" + name + "` |";
      const std::size_t first = section.find(cell);
      if (first != std::string::npos) {
        EXPECT_EQ(section.find(cell, first + 1), std::string::npos) << name;
      }
    }
    begin = end;
  }
}

// The algorithms' and the trainer's defaults lie within their own declared bounds.
TEST(Keys, TheLearningDefaultsAreWithinTheirBounds) {
  EXPECT_NO_THROW(algorithms::trainer_keys().check(algorithms::TrainerConfig{}));
  EXPECT_NO_THROW(algorithms::ppo_keys().check(algorithms::PpoConfig{}));
  EXPECT_NO_THROW(algorithms::cpo_keys().check(algorithms::CpoConfig{}));
  EXPECT_NO_THROW(algorithms::lagrangian_keys().check(algorithms::LagrangianConfig{}));
  EXPECT_NO_THROW(algorithms::pid_keys().check(algorithms::PidConfig{}));
  EXPECT_NO_THROW(checkpoint_keys().check(CheckpointSettings{}));
}

}  // namespace
}  // namespace kerb::cli
