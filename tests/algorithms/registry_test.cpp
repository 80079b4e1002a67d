#include "kerb/algorithms/registry.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

namespace kerb::algorithms {
namespace {

using testing::AllOf;
using testing::HasSubstr;
using testing::ThrowsMessage;

// The registry is the one list: every entry makes the algorithm of its name, names are unique, and
// the derived lists follow it.
TEST(Registry, EveryEntryMakesTheAlgorithmOfItsName) {
  const auto& infos = algorithm_infos();
  ASSERT_FALSE(infos.empty());
  std::set<std::string> names;
  for (const AlgorithmInfo& info : infos) {
    SCOPED_TRACE(info.name);
    EXPECT_TRUE(names.insert(info.name).second) << "named twice";
    EXPECT_GE(info.relative_cost, 1);
    EXPECT_FALSE(info.description.empty());
    sim::Config config = sim::Config::parse("", "empty.toml", "/");
    const std::unique_ptr<Algorithm> algorithm = make_algorithm(info.name, config, 10, 1.0);
    ASSERT_NE(algorithm, nullptr);
    EXPECT_EQ(algorithm->name(), info.name);
    EXPECT_EQ(&algorithm_info(info.name), &info);
    EXPECT_THAT(algorithm_list(), HasSubstr(info.name + " (" + info.description + ")"));
  }
  EXPECT_EQ(algorithm_names().size(), infos.size());
  for (std::size_t k = 0; k < infos.size(); ++k) EXPECT_EQ(algorithm_names()[k], infos[k].name);
}

TEST(Registry, AnUnknownNameIsAnErrorNamingTheKnownOnes) {
  EXPECT_THAT([] { algorithm_info("sac"); },
              ThrowsMessage<sim::ConfigError>(AllOf(HasSubstr("unknown algorithm 'sac'"), HasSubstr("ppo, cpo, pcpo"))));
  sim::Config config = sim::Config::parse("", "empty.toml", "/");
  EXPECT_THAT([&] { make_algorithm("sac", config, 10, 1.0); },
              ThrowsMessage<sim::ConfigError>(HasSubstr("--algo: unknown algorithm 'sac'")));
}

}  // namespace
}  // namespace kerb::algorithms
