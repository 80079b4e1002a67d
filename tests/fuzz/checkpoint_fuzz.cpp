// libFuzzer harness of the checkpoint reader: any file loads into a checkpoint or is refused with an
// exception, with bounded allocations; a loaded policy gives a mean action.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <exception>

#include "fuzz_input.hpp"
#include "kerb/agents/checkpoint.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const kerb::fuzz::InputFile file(data, size);
  if (!file.ok()) return 0;
  try {
    const kerb::agents::Checkpoint checkpoint = kerb::agents::load_checkpoint(file.path());
    const Eigen::VectorXd state = Eigen::VectorXd::Zero(checkpoint.policy.observation_dim());
    (void)checkpoint.policy.mean_action(state);
  } catch (const std::exception&) {  // every refusal is a std::runtime_error naming the file
  }
  return 0;
}
