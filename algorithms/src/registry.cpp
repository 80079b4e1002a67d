#include "kerb/algorithms/registry.hpp"

#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/ppo.hpp"

namespace kerb::algorithms {

const std::vector<std::string>& algorithm_names() {
  static const std::vector<std::string> names{"ppo", "cpo", "pcpo"};
  return names;
}

void load_algorithm_configs(sim::Config& config) {
  load_ppo_config(config);
  load_cpo_config(config);
  load_pcpo_rule(config);
}

std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, double risk_limit) {
  const PpoConfig ppo = load_ppo_config(config);
  const CpoConfig cpo = load_cpo_config(config);
  const PcpoRule rule = load_pcpo_rule(config);
  if (name == "ppo") return std::make_unique<Ppo>(param_count, ppo);
  if (name == "cpo") return std::make_unique<Cpo>(cpo, risk_limit);
  if (name == "pcpo") return std::make_unique<Pcpo>(cpo, risk_limit, rule);
  std::string known;
  for (const std::string& n : algorithm_names()) known += (known.empty() ? "" : ", ") + n;
  throw sim::ConfigError("--algo " + std::string(name) + ": unknown algorithm (known: " + known + ")");
}

}  // namespace kerb::algorithms
