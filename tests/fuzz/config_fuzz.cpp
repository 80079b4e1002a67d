// libFuzzer harness of the configuration loader: any text parses into a Config or gives a
// ConfigError, and every training and algorithm section read from it either loads or names a key.
#include <cstddef>
#include <cstdint>
#include <exception>
#include <string_view>

#include "kerb/algorithms/registry.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    kerb::sim::Config config = kerb::sim::Config::parse(text, "fuzz.toml", "/nonexistent");
    try {
      const kerb::algorithms::TrainerConfig train = kerb::algorithms::load_trainer_config(config);
      kerb::algorithms::load_algorithm_configs(config);
      kerb::algorithms::constraints_of(train, {"risk", "lateral_acceleration"});
    } catch (const kerb::sim::ConfigError&) {
    }
    config.get_string("task", "lane_keeping");
    config.get_path("env.road", "road.csv");
    (void)config.to_toml();
    config.check_all_used();
  } catch (const kerb::sim::ConfigError&) {
  }
  return 0;
}
