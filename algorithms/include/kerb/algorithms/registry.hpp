// The algorithms by name, for the CLI: "ppo", "cpo", "pcpo".
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::algorithms {

/// Names make_algorithm() knows, in the order the CLI lists them.
const std::vector<std::string>& algorithm_names();

/// Reads every algorithm's config section ([ppo], [cpo]) so that all their keys are checked, whichever
/// algorithm runs. Throws sim::ConfigError naming a bad key.
void load_algorithm_configs(sim::Config& config);

/// The algorithm `name` for a policy of `param_count` parameters and the safe limit `risk_limit` on
/// J_risk, configured from `config` (all sections read, as load_algorithm_configs). Throws
/// sim::ConfigError for an unknown name or a bad key.
std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, double risk_limit);

}  // namespace kerb::algorithms
