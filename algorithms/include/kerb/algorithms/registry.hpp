// The algorithms by name: the one place that lists them (the CLI's choices, help texts and
// kerb compare's scheduling all read it).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "kerb/algorithms/algorithm.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/config.hpp"

namespace kerb::algorithms {

/// One algorithm as the command line knows it.
struct AlgorithmInfo {
  std::string name;         ///< the --algo value, e.g. "pcpo"
  std::string description;  ///< a few words for help texts, e.g. "Parallel CPO, the paper's"
  int relative_cost = 1;    ///< a run's cost against PPO's (1): kerb compare starts the costliest runs first
};

/// Every algorithm, in the order the CLI lists them.
const std::vector<AlgorithmInfo>& algorithm_infos();

/// The names of algorithm_infos(), in order.
const std::vector<std::string>& algorithm_names();

/// "ppo (...), cpo (...), pcpo (...)": the names with their descriptions, for help texts.
std::string algorithm_list();

/// The entry named `name`. Throws sim::ConfigError naming the known ones for an unknown name.
const AlgorithmInfo& algorithm_info(std::string_view name);

/// Reads every algorithm's config section ([ppo], [cpo], [pcpo], [lagrangian], [pid]) so that all their keys are checked, whichever
/// algorithm runs. Throws sim::ConfigError naming a bad key.
void load_algorithm_configs(sim::Config& config);

/// Reads every training key of a preset, so that each one is checked whatever runs: [train], [policy]
/// and [critic] (returned), every algorithm's section and train.checkpoint_every. Throws
/// sim::ConfigError naming a bad key.
TrainerConfig read_training_keys(sim::Config& config);

/// The algorithm `name` for a policy of `param_count` parameters and the safe limit `risk_limit` on
/// J_risk, configured from `config` (all sections read, as load_algorithm_configs). Throws
/// sim::ConfigError for an unknown name or a bad key.
std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, double risk_limit);

/// The same for the constraints `constraints` (constraints_of() in trainer.hpp): CPO and Parallel CPO
/// take them all in their step, the Lagrangian methods one multiplier each; PPO and TRPO ignore them.
std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, const Constraints& constraints);

}  // namespace kerb::algorithms
