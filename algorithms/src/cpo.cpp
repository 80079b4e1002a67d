// CPO and Parallel CPO (see cpo.hpp).
#include "kerb/algorithms/cpo.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace kerb::algorithms {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

void check(const CpoConfig& c) {
  if (!(c.max_kl > 0.0) || !std::isfinite(c.max_kl)) throw std::invalid_argument("cpo.max_kl must be > 0");
  if (!(c.damping >= 0.0) || !std::isfinite(c.damping))
    throw std::invalid_argument("cpo.damping must be >= 0");
  if (c.cg_iterations < 1) throw std::invalid_argument("cpo.cg_iterations must be >= 1");
  if (!(c.cg_tolerance >= 0.0)) throw std::invalid_argument("cpo.cg_tolerance must be >= 0");
  if (c.line_search_steps < 1) throw std::invalid_argument("cpo.line_search_steps must be >= 1");
  if (!(c.line_search_ratio > 0.0 && c.line_search_ratio < 1.0))
    throw std::invalid_argument("cpo.line_search_ratio must be in (0, 1)");
}

// Cases 2 to 4 must not lower the reward surrogate; cases 0 and 1 only have to restore feasibility.
bool requires_reward_gain(CpoCase c) {
  return c == CpoCase::kPartlyFeasible || c == CpoCase::kWhollyFeasible || c == CpoCase::kNoConstraint;
}

}  // namespace

CpoConfig load_cpo_config(sim::Config& cfg) {
  CpoConfig c;
  c.max_kl = cfg.get_double("cpo.max_kl", c.max_kl, 1e-12, 10.0);
  c.damping = cfg.get_double("cpo.damping", c.damping, 0.0, 1e6);
  c.cg_iterations = static_cast<int>(cfg.get_int("cpo.cg_iterations", c.cg_iterations, 1, 10000));
  c.cg_tolerance = cfg.get_double("cpo.cg_tolerance", c.cg_tolerance, 0.0, 1.0);
  c.line_search_steps = static_cast<int>(cfg.get_int("cpo.line_search_steps", c.line_search_steps, 1, 1000));
  c.line_search_ratio = cfg.get_double("cpo.line_search_ratio", c.line_search_ratio, 1e-3, 0.999);
  return c;
}

Cpo::Cpo(const CpoConfig& config, double risk_limit) : config_(config), risk_limit_(risk_limit) {
  check(config_);
  if (!std::isfinite(risk_limit)) throw std::invalid_argument("train.risk_limit must be finite");
}

bool Cpo::select_learners(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& /*policy*/,
                          std::vector<char>& selected, std::vector<double>& s_per_learner) {
  selected.assign(batches.size(), 1);
  s_per_learner.assign(batches.size(), kNan);
  return !batches.empty();
}

double Cpo::learner_s(std::size_t i, const LearnerBatch& batch, const agents::GaussianPolicy& policy,
                      double& b_norm_sq) {
  LearnerScratch& k = learner_scratch_[i];
  const agents::SampleSet& set = *batch.samples;
  const Eigen::Index n = set.size();
  b_norm_sq = 0.0;
  if (n == 0) return 0.0;
  // b_i: the risk surrogate's gradient with the risk advantages centred over this learner's samples.
  const double centre = batch.risk_advantages.mean();
  k.weights = (batch.risk_advantages.array() - centre) / static_cast<double>(n);
  policy.log_prob(set.observations, set.actions, k.ws);
  k.b.setZero(policy.param_count());
  policy.log_prob_gradient_after_log_prob(set.actions, k.weights, k.ws, k.b);
  b_norm_sq = k.b.squaredNorm();
  if (b_norm_sq <= config_.tolerances.b_negligible) return 0.0;
  // k.ws holds the forward pass of log_prob() above: every product reuses it.
  auto fvp = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
    policy.fisher_vector_product_after_forward(v, config_.damping, k.ws, out);
  };
  const CgResult cg = conjugate_gradient(fvp, k.b, config_.cg_iterations, config_.cg_tolerance, k.p, k.cg);
  return cg.finite ? k.b.dot(k.p) : kNan;
}

void Cpo::prepare_chunks(const agents::GaussianPolicy& policy) {
  // 256 samples per chunk: wide enough for efficient matrix products, many enough to share out.
  constexpr Eigen::Index kChunk = 256;
  const Eigen::Index total = samples_.states.cols();
  const auto count = static_cast<std::size_t>((total + kChunk - 1) / kChunk);
  chunks_.resize(count);
  for (std::size_t k = 0; k < count; ++k) {
    chunks_[k].begin = static_cast<Eigen::Index>(k) * kChunk;
    chunks_[k].size = std::min(kChunk, total - chunks_[k].begin);
    chunks_[k].product.resize(policy.param_count());
  }
  for_each_index(count, [&](std::size_t k) {
    Chunk& c = chunks_[k];
    policy.forward(samples_.states.middleCols(c.begin, c.size), c.ws);
  });
}

void Cpo::pooled_fisher(const agents::GaussianPolicy& policy, const Eigen::VectorXd& v,
                        Eigen::VectorXd& out) {
  for_each_index(chunks_.size(), [&](std::size_t k) {
    policy.fisher_vector_product_after_forward(v, 0.0, chunks_[k].ws, chunks_[k].product);
  });
  // Each chunk's product is the mean over its samples: weight by its share of the pool.
  const auto total = static_cast<double>(samples_.states.cols());
  out = config_.damping * v;
  for (const Chunk& c : chunks_) out.noalias() += (static_cast<double>(c.size) / total) * c.product;
}

double Cpo::pool(std::span<const LearnerBatch> batches, const std::vector<char>& selected) {
  samples_.gather(batches, &selected);
  // Reward advantages standardized, risk advantages only centred (their scale is the constraint's).
  samples_.standardize_advantages();
  if (samples_.size() > 0) samples_.risk_advantages.array() -= samples_.risk_advantages.mean();
  return samples_.risk_estimate;  // the pooled J_risk: the mean over its samples
}

void Cpo::evaluate(const agents::GaussianPolicy& policy, double& reward_change, double& risk_change,
                   double& kl) {
  for_each_index(chunks_.size(), [&](std::size_t k) {
    Chunk& c = chunks_[k];
    const Eigen::VectorXd& log_probs = policy.log_prob(samples_.states.middleCols(c.begin, c.size),
                                                       samples_.actions.middleCols(c.begin, c.size), c.ws);
    c.reward = 0.0;
    c.risk = 0.0;
    for (Eigen::Index i = 0; i < c.size; ++i) {
      const Eigen::Index j = c.begin + i;
      const double ratio = std::exp(log_probs(i) - samples_.old_log_probs(j));
      c.reward += (ratio - 1.0) * samples_.advantages(j);
      c.risk += (ratio - 1.0) * samples_.risk_advantages(j);
    }
    c.kl = static_cast<double>(c.size) *
           agents::GaussianPolicy::kl(samples_.old_mean.middleCols(c.begin, c.size),
                                      samples_.old_std.middleCols(c.begin, c.size), c.ws.mean, c.ws.stddev,
                                      c.kl_per_sample);
  });
  // The surrogates mean(rho A) minus their values at the old policy, mean(A); sums in chunk order.
  double reward = 0.0, risk = 0.0, kl_sum = 0.0;
  for (const Chunk& c : chunks_) {
    reward += c.reward;
    risk += c.risk;
    kl_sum += c.kl;
  }
  const auto n = static_cast<double>(samples_.states.cols());
  reward_change = reward / n;
  risk_change = risk / n;
  kl = kl_sum / n;
}

UpdateDiagnostics Cpo::update(std::span<const LearnerBatch> batches, agents::GaussianPolicy& policy,
                              sim::Rng& /*rng*/) {
  UpdateDiagnostics out;
  out.policy_changed = false;
  if (batches.empty()) {
    out.note = "no learners";
    return out;
  }
  const std::size_t learners = batches.size();
  if (learner_scratch_.size() < learners) learner_scratch_.resize(learners);
  const bool any_selected = select_learners(batches, policy, selected_, s_per_learner_);
  int feasible = 0;
  for (const char s : selected_) feasible += s ? 1 : 0;
  if (!any_selected) selected_.assign(learners, 1);  // recovery from every learner's samples
  const double j_risk = pool(batches, selected_);
  const double c = j_risk - risk_limit_;
  const Eigen::Index total = samples_.states.cols();

  LinearizedProblem problem;
  problem.c = c;
  problem.delta = config_.max_kl;
  LinearizedStep step;
  CgResult cg_g, cg_b;
  double reward_change = 0.0, risk_change = 0.0, kl = 0.0, fraction = 0.0;
  double step_norm = 0.0;  // Euclidean length of the accepted parameter change
  int trials = 0;
  if (total == 0) {
    step.cpo_case = CpoCase::kNoStep;
    step.reason = "no samples";
  } else {
    // g and b at the old policy: one forward pass, two reverse passes (rho = 1, d rho = d log pi).
    const Eigen::Index params = policy.param_count();
    policy.log_prob(samples_.states, samples_.actions, ws_);
    weights_ = samples_.advantages / static_cast<double>(total);
    g_.setZero(params);
    policy.log_prob_gradient_after_log_prob(samples_.actions, weights_, ws_, g_);
    weights_ = samples_.risk_advantages / static_cast<double>(total);
    b_.setZero(params);
    policy.log_prob_gradient_after_log_prob(samples_.actions, weights_, ws_, b_);
    problem.b_norm_sq = b_.squaredNorm();

    // The Fisher-vector products of both solves reuse one forward pass per chunk of the pool.
    prepare_chunks(policy);
    auto fvp = [&](const Eigen::VectorXd& v, Eigen::VectorXd& result) { pooled_fisher(policy, v, result); };
    cg_g = conjugate_gradient(fvp, g_, config_.cg_iterations, config_.cg_tolerance, x_g_, cg_ws_);
    if (problem.b_norm_sq > config_.tolerances.b_negligible) {
      cg_b = conjugate_gradient(fvp, b_, config_.cg_iterations, config_.cg_tolerance, p_, cg_ws_);
    } else {
      p_.setZero(params);
    }
    problem.q = g_.dot(x_g_);
    problem.r = g_.dot(p_);
    problem.s = b_.dot(p_);
    if (!cg_g.finite || !cg_b.finite) {
      step.cpo_case = CpoCase::kInvalid;
      step.reason = "conjugate gradient produced a non-finite value";
    } else if (!any_selected) {
      // Parallel CPO with no feasible learner: the recovery step on all samples.
      if (problem.b_norm_sq <= config_.tolerances.b_negligible || !(problem.s > 0.0)) {
        step.cpo_case = CpoCase::kNoStep;
        step.reason = "no feasible learner and a negligible risk gradient: no direction reduces the risk";
      } else {
        step.cpo_case = CpoCase::kRecovery;
        step.coef_b = -std::sqrt(2.0 * config_.max_kl / problem.s);
        step.predicted_gain = step.coef_b * problem.r;
        step.predicted_risk_change = step.coef_b * problem.s;
      }
    } else {
      step = solve_linearized_step(problem, config_.tolerances);
    }

    if (step.moves()) {
      step_ = step.coef_g * x_g_ + step.coef_b * p_;
      theta_ = policy.params();
      const double risk_allowance = std::max(-c, 0.0);
      const char* rejection = "";
      double scale = 1.0;
      for (int j = 0; j < config_.line_search_steps; ++j, scale *= config_.line_search_ratio) {
        policy.params() = theta_ + scale * step_;
        ++trials;
        evaluate(policy, reward_change, risk_change, kl);
        if (!std::isfinite(reward_change) || !std::isfinite(risk_change) || !std::isfinite(kl)) {
          rejection = "non-finite surrogate or KL";
        } else if (kl > config_.max_kl) {
          rejection = "KL above max_kl";
        } else if (risk_change > risk_allowance) {
          rejection = "risk surrogate rose more than max(-c, 0)";
        } else if (requires_reward_gain(step.cpo_case) && reward_change < 0.0) {
          rejection = "reward surrogate fell";
        } else {
          fraction = scale;
          break;
        }
      }
      if (fraction > 0.0) {
        step_norm = fraction * step_.norm();
        out.policy_changed = true;
        out.gradient_steps = 1;
      } else {
        policy.params() = theta_;
        out.note = std::string("line search rejected every fraction (last: ") + rejection + ")";
        evaluate(policy, reward_change, risk_change, kl);  // the kept policy's values: 0 change
      }
    } else {
      out.note = std::string("no step: ") + step.reason;
    }
    out.entropy = policy.entropy(samples_.states, ws_).mean();
  }
  if (out.note.empty() && step.reason[0] != '\0') out.note = step.reason;
  out.kl = kl;
  out.surrogate_before = 0.0;  // mean(rho A) - mean(A) at rho = 1
  out.surrogate_after = reward_change;

  auto& e = out.extra;
  e.reserve(16 + 2 * learners);
  e.emplace_back("feasible_learners", static_cast<double>(feasible));
  e.emplace_back("c", c);
  e.emplace_back("q", problem.q);
  e.emplace_back("r", problem.r);
  e.emplace_back("s", problem.s);
  e.emplace_back("case", static_cast<double>(static_cast<int>(step.cpo_case)));
  e.emplace_back("lambda", step.lambda);
  e.emplace_back("nu", step.nu);
  e.emplace_back("predicted_gain", step.predicted_gain);
  e.emplace_back("predicted_risk_change", step.predicted_risk_change);
  e.emplace_back("reward_surrogate_change", reward_change);
  e.emplace_back("risk_surrogate_change", risk_change);
  e.emplace_back("line_search_fraction", fraction);
  e.emplace_back("line_search_trials", static_cast<double>(trials));
  e.emplace_back("step_norm", step_norm);
  e.emplace_back("cg_residual_g", cg_g.residual_norm);
  e.emplace_back("cg_residual_b", cg_b.residual_norm);
  e.emplace_back("cg_iterations_g", static_cast<double>(cg_g.iterations));
  e.emplace_back("cg_iterations_b", static_cast<double>(cg_b.iterations));
  for (std::size_t i = 0; i < learners; ++i)
    e.emplace_back("c_" + std::to_string(i), batches[i].risk_estimate - risk_limit_);
  for (std::size_t i = 0; i < learners; ++i) e.emplace_back("s_" + std::to_string(i), s_per_learner_[i]);
  return out;
}

bool Pcpo::select_learners(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                           std::vector<char>& selected, std::vector<double>& s_per_learner) {
  selected.assign(batches.size(), 0);
  s_per_learner.assign(batches.size(), kNan);
  // Every learner's s_i on its own samples, in parallel (each writes only its own entries).
  for_each_index(batches.size(), [&](std::size_t i) {
    double b_norm_sq = 0.0;
    const double s = learner_s(i, batches[i], policy, b_norm_sq);
    s_per_learner[i] = s;
    const double c = batches[i].risk_estimate - risk_limit();
    // mission.md erratum 1: infeasible iff c > 0 and c^2 / s > 2 delta (s = 0 when b is negligible).
    selected[i] = std::isfinite(s) && linearized_feasible(c, s, config().max_kl) ? 1 : 0;
  });
  bool any = false;
  for (const char s : selected) any = any || s != 0;
  return any;
}

}  // namespace kerb::algorithms
