// libFuzzer harness of the road CSV loader: any file loads into a road or gives a RoadError (or a
// ConfigError); a loaded road answers projections.
#include <cstddef>
#include <cstdint>
#include <exception>

#include "fuzz_input.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/road.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const kerb::fuzz::InputFile file(data, size);
  if (!file.ok()) return 0;
  try {
    const kerb::sim::Road road = kerb::sim::Road::load_csv(file.path());
    (void)road.at(0.5 * road.length_m());
  } catch (const kerb::sim::RoadError&) {
  } catch (const kerb::sim::ConfigError&) {
  }
  return 0;
}
