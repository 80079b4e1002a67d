// Learners' sample sets drawn from a small policy, with chosen advantages and risk estimates, for the
// algorithm tests (CPO, Parallel CPO, TRPO and the Lagrangian methods).
#pragma once

#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

#include "kerb/agents/learners.hpp"
#include "kerb/agents/policy.hpp"
#include "kerb/algorithms/algorithm.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::algorithms::test_support {

/// The diagnostic `name` of an update (UpdateDiagnostics::extra); a test failure and NaN when absent.
inline double extra(const UpdateDiagnostics& d, const std::string& name) {
  for (const auto& [key, value] : d.extra)
    if (key == name) return value;
  ADD_FAILURE() << "no diagnostic " << name;
  return std::numeric_limits<double>::quiet_NaN();
}

/// One sample set per entry of `risk_estimates`, `steps` samples each, from a 2-input, 1-action policy
/// (hidden 16 x 16). With z an action's offset from the policy's mean in standard deviations, the
/// reward advantage is z + 0.3 noise (the reward prefers actions above the mean) and the risk
/// advantage risk_slope z + risk_noise noise.
struct SampleBatches {
  agents::GaussianPolicy policy{2, {-0.8}, {0.8}, agents::PolicyConfig{{16, 16}, 0.2, 1e-3, 0.5}};
  std::vector<agents::SampleSet> sets;
  std::vector<LearnerBatch> batches;

  SampleBatches(const std::vector<double>& risk_estimates, Eigen::Index steps, double risk_slope, double risk_noise) {
    sim::Rng rng(11, 0);
    policy.init(rng);
    sets.resize(risk_estimates.size());
    batches.resize(risk_estimates.size());
    agents::PolicyWorkspace ws;
    for (std::size_t i = 0; i < sets.size(); ++i) {
      agents::SampleSet& s = sets[i];
      s.observations.resize(2, steps);
      for (Eigen::Index t = 0; t < steps; ++t) s.observations.col(t) << rng.normal(), rng.normal();
      s.actions = policy.sample(s.observations, rng, ws);
      s.log_probs = policy.log_prob(s.observations, s.actions, ws);
      s.old_mean = ws.mean;
      s.old_std = ws.stddev;
      s.rewards.setZero(steps);
      LearnerBatch& b = batches[i];
      b.samples = &s;
      b.advantages.resize(steps);
      b.risk_advantages.assign(1, Eigen::VectorXd(steps));
      for (Eigen::Index t = 0; t < steps; ++t) {
        const double z = (s.actions(0, t) - s.old_mean(0, t)) / s.old_std(0, t);
        b.advantages(t) = z + 0.3 * rng.normal();
        b.risk_advantages[0](t) = risk_slope * z + risk_noise * rng.normal();
      }
      b.risk_estimates = Eigen::VectorXd::Constant(1, risk_estimates[i]);
    }
  }
  SampleBatches(const SampleBatches&) = delete;  // the batches point into the sets
  SampleBatches& operator=(const SampleBatches&) = delete;
};

}  // namespace kerb::algorithms::test_support
