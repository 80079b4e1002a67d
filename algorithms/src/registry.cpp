#include "kerb/algorithms/registry.hpp"

#include <functional>

#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/algorithms/ppo.hpp"

namespace kerb::algorithms {

namespace {

// The configuration every algorithm's constructor may need, read once per make_algorithm.
struct Settings {
  PpoConfig ppo;
  CpoConfig cpo;
  PcpoRule rule;
  LagrangianConfig lagrangian;
  PidConfig pid;
  Eigen::Index param_count;
  Constraints constraints;

  // One multiplier of type M per constraint, in a penalty.
  template <class M, class Config>
  RiskPenalty penalty(const Config& config) const {
    return RiskPenalty(multipliers_for(constraints, [&](double limit) { return std::make_unique<M>(config, limit); }),
                       constraints);
  }
};

struct Entry {
  AlgorithmInfo info;
  std::function<std::unique_ptr<Algorithm>(const Settings&)> make;
};

// The registry. Relative costs: one run of the intersection preset, PPO 174 s, CPO 197 s, PCPO
// 256 s (kerb compare's summary); lane keeping 9.6, 13.7, 17.7 s.
const std::vector<Entry>& entries() {
  static const std::vector<Entry> table{
      {{"ppo", "PPO, clipped surrogate, risk-blind", 1},
       [](const Settings& s) { return std::make_unique<Ppo>(s.param_count, s.ppo); }},
      {{"cpo", "CPO, Achiam et al. 2017", 2},
       [](const Settings& s) { return std::make_unique<Cpo>(s.cpo, s.constraints); }},
      {{"pcpo", "Parallel CPO, the paper's", 3},
       [](const Settings& s) { return std::make_unique<Pcpo>(s.cpo, s.constraints, s.rule); }},
      {{"trpo", "TRPO, CPO's step without the constraint, risk-blind", 2},
       [](const Settings& s) { return std::make_unique<Trpo>(s.cpo, s.constraints, RiskPenalty(), "trpo"); }},
      {{"ppo-lag", "PPO with a Lagrange multiplier on the risk", 1},
       [](const Settings& s) {
         return std::make_unique<Ppo>(s.param_count, s.ppo, s.penalty<LagrangeMultiplier>(s.lagrangian), "ppo-lag");
       }},
      {{"trpo-lag", "TRPO with a Lagrange multiplier on the risk", 2},
       [](const Settings& s) {
         return std::make_unique<Trpo>(s.cpo, s.constraints, s.penalty<LagrangeMultiplier>(s.lagrangian), "trpo-lag");
       }},
      {{"pid-lag", "PPO with the PID Lagrangian of Stooke et al. 2020", 1},
       [](const Settings& s) {
         return std::make_unique<Ppo>(s.param_count, s.ppo, s.penalty<PidMultiplier>(s.pid), "pid-lag");
       }},
  };
  return table;
}

// "unknown algorithm 'x' (known: ppo, cpo, pcpo)".
std::string unknown_algorithm(std::string_view name) {
  std::string known;
  for (const Entry& e : entries()) known += (known.empty() ? "" : ", ") + e.info.name;
  return "unknown algorithm '" + std::string(name) + "' (known: " + known + ")";
}

}  // namespace

const std::vector<AlgorithmInfo>& algorithm_infos() {
  static const std::vector<AlgorithmInfo> infos = [] {
    std::vector<AlgorithmInfo> out;
    for (const Entry& e : entries()) out.push_back(e.info);
    return out;
  }();
  return infos;
}

const std::vector<std::string>& algorithm_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const AlgorithmInfo& info : algorithm_infos()) out.push_back(info.name);
    return out;
  }();
  return names;
}

std::string algorithm_list() {
  std::string out;
  for (const Entry& e : entries()) out += (out.empty() ? "" : ", ") + e.info.name + " (" + e.info.description + ")";
  return out;
}

const AlgorithmInfo& algorithm_info(std::string_view name) {
  for (const AlgorithmInfo& info : algorithm_infos())
    if (info.name == name) return info;
  throw sim::ConfigError(unknown_algorithm(name));
}

void load_algorithm_configs(sim::Config& config) {
  load_ppo_config(config);
  load_cpo_config(config);
  load_pcpo_rule(config);
  load_lagrangian_config(config);
  load_pid_config(config);
}

std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, double risk_limit) {
  return make_algorithm(name, config, param_count, Constraints::single(risk_limit));
}

std::unique_ptr<Algorithm> make_algorithm(std::string_view name, sim::Config& config,
                                          Eigen::Index param_count, const Constraints& constraints) {
  const Settings settings{load_ppo_config(config),        load_cpo_config(config), load_pcpo_rule(config),
                          load_lagrangian_config(config), load_pid_config(config), param_count,
                          constraints};
  for (const Entry& e : entries())
    if (e.info.name == name) return e.make(settings);
  throw sim::ConfigError("--algo: " + unknown_algorithm(name));
}

TrainerConfig read_training_keys(sim::Config& config) {
  TrainerConfig train = load_trainer_config(config);
  load_algorithm_configs(config);
  CheckpointSettings checkpoints;
  checkpoint_keys().read(config, checkpoints);
  return train;
}

}  // namespace kerb::algorithms
