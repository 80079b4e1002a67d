#include "kerb/algorithms/algorithm.hpp"

#include <cmath>
#include <stdexcept>

namespace kerb::algorithms {

void require_no_state(std::string_view algorithm, const AlgorithmState& state) {
  if (!state.empty())
    throw std::invalid_argument("algorithm state: " + std::string(algorithm) + " keeps none, the checkpoint has '" +
                                state.front().first + "'");
}

void Algorithm::restore(const AlgorithmState& state) { require_no_state(name(), state); }

void PooledSamples::gather(std::span<const LearnerBatch> batches, const std::vector<char>* selected) {
  auto taken = [&](std::size_t i) { return selected == nullptr || (*selected)[i] != 0; };
  Eigen::Index total = 0;
  for (std::size_t i = 0; i < batches.size(); ++i)
    if (taken(i)) total += batches[i].samples->size();
  risk_estimate = 0.0;
  if (batches.empty()) {
    states.resize(0, 0);
    return;
  }
  const agents::SampleSet& first = *batches.front().samples;
  states.resize(first.observations.rows(), total);
  actions.resize(first.actions.rows(), total);
  old_mean.resize(first.actions.rows(), total);
  old_std.resize(first.actions.rows(), total);
  old_log_probs.resize(total);
  advantages.resize(total);
  risk_advantages.resize(total);
  Eigen::Index at = 0;
  double risk_sum = 0.0;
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
    risk_advantages.segment(at, n) = batches[i].risk_advantages;
    risk_sum += batches[i].risk_estimate * static_cast<double>(n);
    at += n;
  }
  if (total > 0) risk_estimate = risk_sum / static_cast<double>(total);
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
