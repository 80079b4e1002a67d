#include "kerb/algorithms/algorithm.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace kerb::algorithms {

void require_no_state(std::string_view algorithm, const AlgorithmState& state) {
  if (!state.empty())
    throw std::invalid_argument("algorithm state: " + std::string(algorithm) + " keeps none, the checkpoint has '" +
                                state.front().first + "'");
}

void Algorithm::restore(const AlgorithmState& state) { require_no_state(name(), state); }

void Algorithm::restore_resume_state(const agents::NamedWords& state) {
  if (!state.empty())
    throw std::invalid_argument("training state: " + std::string(name()) + " keeps no resume state, the checkpoint has '" +
                                state.front().first + "'");
}

void Constraints::check() const {
  if (limits.empty() || limits.size() > 8)
    throw std::invalid_argument("the algorithms take 1 to 8 constraints, not " + std::to_string(limits.size()));
  if (names.size() != limits.size())
    throw std::invalid_argument("constraints: " + std::to_string(names.size()) + " names for " +
                                std::to_string(limits.size()) + " limits");
  for (std::size_t i = 0; i < limits.size(); ++i) {
    if (names[i].empty()) throw std::invalid_argument("constraints: constraint " + std::to_string(i) + " has no name");
    if (!std::isfinite(limits[i]))
      throw std::invalid_argument(i == 0 ? std::string("train.risk_limit must be finite")
                                         : "train.risk_limit" + suffix(i) + " must be finite");
  }
}

void PooledSamples::gather(std::span<const LearnerBatch> batches, const std::vector<char>* selected) {
  auto taken = [&](std::size_t i) { return selected == nullptr || (*selected)[i] != 0; };
  Eigen::Index total = 0;
  for (std::size_t i = 0; i < batches.size(); ++i)
    if (taken(i)) total += batches[i].samples->size();
  const std::size_t m = batches.empty() ? 0 : batches.front().risk_advantages.size();
  risk_estimates.setZero(static_cast<Eigen::Index>(m));
  if (batches.empty()) {
    states.resize(0, 0);
    risk_advantages.clear();
    return;
  }
  const agents::SampleSet& first = *batches.front().samples;
  states.resize(first.observations.rows(), total);
  actions.resize(first.actions.rows(), total);
  old_mean.resize(first.actions.rows(), total);
  old_std.resize(first.actions.rows(), total);
  old_log_probs.resize(total);
  advantages.resize(total);
  risk_advantages.resize(m);
  for (Eigen::VectorXd& r : risk_advantages) r.resize(total);
  Eigen::Index at = 0;
  double risk_total = 0.0;
  for (std::size_t i = 0; i < batches.size(); ++i) {
    if (!taken(i)) continue;
    const agents::SampleSet& s = *batches[i].samples;
    const Eigen::Index n = s.size();
    states.middleCols(at, n) = s.observations;
    actions.middleCols(at, n) = s.actions;
    old_mean.middleCols(at, n) = s.old_mean;
    old_std.middleCols(at, n) = s.old_std;
    old_log_probs.segment(at, n) = s.log_probs;
    advantages.segment(at, n) = batches[i].advantages;
    for (std::size_t k = 0; k < m; ++k) {
      risk_advantages[k].segment(at, n) = batches[i].risk_advantages[k];
      risk_estimates(static_cast<Eigen::Index>(k)) +=
          batches[i].risk_estimates(static_cast<Eigen::Index>(k)) * batches[i].risk_weight();
    }
    risk_total += batches[i].risk_weight();
    at += n;
  }
  if (risk_total > 0) risk_estimates /= risk_total;
}

void standardize(const Eigen::VectorXd& v, Eigen::VectorXd& out) {
  if (v.size() == 0) {
    out.resize(0);
    return;
  }
  const double mean = v.mean();
  const double sd = std::sqrt((v.array() - mean).square().mean());
  out = (v.array() - mean) / (sd + 1e-8);
}

void PooledSamples::standardize_advantages() { standardize(advantages, advantages); }

}  // namespace kerb::algorithms
