// libFuzzer harness of the intersection layout loader: any file loads into a layout or gives an
// IntersectionLayoutError; a loaded layout's paths answer poses.
#include <cstddef>
#include <cstdint>
#include <exception>

#include "fuzz_input.hpp"
#include "kerb/sim/config.hpp"
#include "kerb/sim/intersection.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const kerb::fuzz::InputFile file(data, size);
  if (!file.ok()) return 0;
  try {
    const kerb::sim::IntersectionLayout layout = kerb::sim::load_intersection_layout(file.path());
    for (const auto& path : layout.paths) (void)path.at(0.5 * path.exit_s_m());
  } catch (const kerb::sim::IntersectionLayoutError&) {
  } catch (const kerb::sim::ConfigError&) {
  }
  return 0;
}
