// CPO and Parallel CPO (see cpo.hpp).
#include "kerb/algorithms/cpo.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace kerb::algorithms {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// J_risk_i of every learner's samples: the learners' J_risk_i weighted by the steps each averages over.
Eigen::VectorXd every_learner_risk(std::span<const LearnerBatch> batches, Eigen::Index constraints) {
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(constraints);
  double samples = 0.0;
  for (const LearnerBatch& b : batches) {
    sum += b.risk_estimates * b.risk_weight();
    samples += b.risk_weight();
  }
  if (samples > 0.0) sum /= samples;
  return sum;
}

// S = B^T H^-1 B from the b_i and p_i = H^-1 b_i, symmetrized (it is, up to rounding) when m > 1; for
// one constraint b^T p.
Eigen::MatrixXd risk_gram(const std::vector<Eigen::VectorXd>& b, const std::vector<Eigen::VectorXd>& p) {
  const auto m = static_cast<Eigen::Index>(b.size());
  Eigen::MatrixXd S(m, m);
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index k = 0; k < m; ++k) S(j, k) = b[static_cast<std::size_t>(j)].dot(p[static_cast<std::size_t>(k)]);
  if (m > 1) S = (0.5 * (S + S.transpose())).eval();
  return S;
}

// The limits d_i as a vector.
Eigen::VectorXd limits_of(const Constraints& constraints) {
  return Eigen::Map<const Eigen::VectorXd>(constraints.limits.data(),
                                           static_cast<Eigen::Index>(constraints.limits.size()));
}


// Solves (F + damping I) x_j = b_j exactly on the forward pass ws holds for every b_j not zero (the others
// get x_j = 0), as conjugate gradient's results: no iterations, and with `residuals` the residual |b_j -
// (F + damping I) x_j| through one Fisher product each (into product).
void solve_fisher_exactly(const agents::GaussianPolicy& policy, double damping, agents::PolicyWorkspace& ws,
                          const std::vector<const Eigen::VectorXd*>& b, const std::vector<Eigen::VectorXd*>& x,
                          CgResult* results, bool residuals, Eigen::MatrixXd& rhs, Eigen::MatrixXd& solution,
                          Eigen::VectorXd& product) {
  const Eigen::Index params = policy.param_count();
  Eigen::Index columns = 0;
  for (const Eigen::VectorXd* v : b) columns += v->squaredNorm() > 0.0 ? 1 : 0;
  rhs.resize(params, columns);
  solution.resize(params, columns);
  Eigen::Index c = 0;
  for (const Eigen::VectorXd* v : b)
    if (v->squaredNorm() > 0.0) rhs.col(c++) = *v;
  const bool finite = columns == 0 || policy.fisher_solve_after_forward(rhs, damping, ws, solution);
  c = 0;
  for (std::size_t j = 0; j < b.size(); ++j) {
    results[j] = CgResult{};
    if (b[j]->squaredNorm() == 0.0) {
      x[j]->setZero(params);
      continue;
    }
    *x[j] = solution.col(c++);
    results[j].finite = finite;
    if (finite && residuals) {
      policy.fisher_vector_product_after_forward(*x[j], damping, ws, product);
      results[j].residual_norm = (*b[j] - product).norm();
      results[j].finite = std::isfinite(results[j].residual_norm);
    }
  }
}

// Cases 2 to 4 must not lower the reward surrogate; cases 0 and 1 only have to restore feasibility.
bool requires_reward_gain(CpoCase c) {
  return c == CpoCase::kPartlyFeasible || c == CpoCase::kWhollyFeasible || c == CpoCase::kNoConstraint;
}

}  // namespace

bool solves_fisher_exactly(const CpoConfig& config, Eigen::Index actions, Eigen::Index samples) {
  if (!(config.damping > 0.0) || samples < 1 || samples > kFisherChunk) return false;
  return config.fisher_solve == FisherSolve::kExact ||
         (config.fisher_solve == FisherSolve::kAuto && 2 * actions * samples <= kExactFisherRows);
}

Eigen::Index fisher_stride(const CpoConfig& config) {
  return static_cast<Eigen::Index>(std::max(1.0, std::round(1.0 / config.fisher_fraction)));
}

namespace {

// The Fisher's samples among `samples` (every fisher_stride()-th, the first included).
Eigen::Index fisher_samples(const CpoConfig& config, Eigen::Index samples) {
  const Eigen::Index stride = fisher_stride(config);
  return (samples + stride - 1) / stride;
}

}  // namespace

const sim::KeyTable<CpoConfig>& cpo_keys() {
  static const sim::KeyTable<CpoConfig> keys =
      sim::KeyTable<CpoConfig>()
          .real("cpo.max_kl", &CpoConfig::max_kl, 1e-12, 10.0, "nats",
                "delta of the trust region 1/2 x^T H x <= delta and of the line search's KL bound (paper: 1e-3)")
          .real("cpo.damping", &CpoConfig::damping, 0.0, 1e6, "", "added to the Fisher matrix: F + damping I")
          .integer("cpo.cg_iterations", &CpoConfig::cg_iterations, 1, 10000, "", "conjugate-gradient iterations per solve")
          .real("cpo.cg_tolerance", &CpoConfig::cg_tolerance, 0.0, 1.0, "",
                "CG stops once |residual| <= this x |right-hand side|")
          .integer("cpo.line_search_steps", &CpoConfig::line_search_steps, 1, 1000, "",
                   "backtracking fractions ratio^j, j = 0 .. steps - 1, tried in turn")
          .real("cpo.line_search_ratio", &CpoConfig::line_search_ratio, 1e-3, 0.999, "", "the backtracking factor")
          .real("cpo.fisher_fraction", &CpoConfig::fisher_fraction, 1e-3, 1.0, "",
                "share of the samples in the Fisher-vector products (every round(1 / this)-th)")
          .choice("cpo.fisher_solve", &CpoConfig::fisher_solve,
                  {{"cg", FisherSolve::kCg}, {"exact", FisherSolve::kExact}, {"auto", FisherSolve::kAuto}},
                  "how (F + damping I) x = b is solved: \"cg\", conjugate gradient (the paper's); \"exact\", "
                  "through the samples' Gram matrix where the Fisher has at most 256 samples and damping > 0; "
                  "\"auto\", exact where its Gram matrix has at most 256 rows (2 x actions x samples), there "
                  "the cheaper");
  return keys;
}

CpoConfig load_cpo_config(sim::Config& cfg) {
  CpoConfig c;
  cpo_keys().read(cfg, c);
  return c;
}

Cpo::Cpo(const CpoConfig& config, double risk_limit) : Cpo(config, Constraints::single(risk_limit)) {}

Cpo::Cpo(const CpoConfig& config, Constraints constraints) : Cpo(config, std::move(constraints), true, RiskPenalty()) {}

Cpo::Cpo(const CpoConfig& config, Constraints constraints, bool constrained, RiskPenalty penalty)
    : config_(config), constraints_(std::move(constraints)), constrained_(constrained), penalty_(std::move(penalty)) {
  cpo_keys().check(config_);
  constraints_.check();
  if (constrained_ && penalty_.active()) throw std::logic_error("CPO takes no multiplier: its constraint is exact");
  b_.resize(constraints_.size());
  p_.resize(constraints_.size());
}

Trpo::Trpo(const CpoConfig& config, double risk_limit, std::unique_ptr<RiskMultiplier> multiplier,
           std::string name)
    : Cpo(config, Constraints::single(risk_limit), false, RiskPenalty::single(std::move(multiplier))),
      name_(std::move(name)) {}

Trpo::Trpo(const CpoConfig& config, Constraints constraints, RiskPenalty penalty, std::string name)
    : Cpo(config, std::move(constraints), false, std::move(penalty)), name_(std::move(name)) {}

void Cpo::plan_step(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& /*policy*/,
                    StepPlan& plan) {
  plan.reward_learners.assign(batches.size(), 1);
  plan.risk_learners.assign(batches.size(), 1);
  plan.risk_estimates.resize(0);
  plan.recovery = false;
  plan.feasible_learners = static_cast<int>(batches.size());
  plan.s_per_learner.assign(batches.size(), kNan);
}

Eigen::MatrixXd Cpo::pooled_S(std::span<const LearnerBatch> batches, const std::vector<char>& learners,
                              const agents::GaussianPolicy& policy) {
  const auto m = static_cast<Eigen::Index>(constraints_.size());
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(m, m);
  samples_.gather(batches, &learners);
  const Eigen::Index total = samples_.size();
  if (total == 0) return S;
  for (Eigen::VectorXd& a : samples_.risk_advantages) a.array() -= a.mean();
  policy.log_prob(samples_.states, samples_.actions, ws_);
  risk_gradients(policy);
  bool prepared = false;
  auto fvp = [&](const Eigen::VectorXd& v, Eigen::VectorXd& result) { pooled_fisher(policy, v, result); };
  if (solves_fisher_exactly(config_, policy.action_dim(), fisher_samples(config_, total))) {
    prepare_chunks(policy);
    std::vector<const Eigen::VectorXd*> rhs;
    std::vector<Eigen::VectorXd*> x;
    for (std::size_t i = 0; i < b_.size(); ++i) {
      rhs.push_back(&b_[i]);
      x.push_back(&p_[i]);
    }
    std::vector<CgResult> results(b_.size());
    solve_fisher_exactly(policy, config_.damping, fisher_chunks_[0].ws, rhs, x, results.data(), false, exact_rhs_,
                         exact_x_, fisher_chunks_[0].product);
    for (std::size_t i = 0; i < b_.size(); ++i)
      if (!results[i].finite) p_[i].setConstant(policy.param_count(), kNan);
    return risk_gram(b_, p_);
  }
  for (Eigen::Index k = 0; k < m; ++k) {
    const auto i = static_cast<std::size_t>(k);
    if (b_[i].squaredNorm() == 0.0) {
      p_[i].setZero(policy.param_count());
      continue;
    }
    if (!prepared) prepare_chunks(policy);
    prepared = true;
    const CgResult cg = conjugate_gradient(fvp, b_[i], config_.cg_iterations, config_.cg_tolerance, p_[i], cg_ws_);
    if (!cg.finite) p_[i].setConstant(policy.param_count(), kNan);
  }
  return risk_gram(b_, p_);
}

void Cpo::risk_gradients(const agents::GaussianPolicy& policy) {
  const auto total = static_cast<double>(samples_.size());
  for (std::size_t k = 0; k < constraints_.size(); ++k) {
    weights_ = samples_.risk_advantages[k] / total;
    b_[k].setZero(policy.param_count());
    policy.log_prob_gradient_after_log_prob(samples_.actions, weights_, ws_, b_[k]);
  }
}

void Cpo::prepare_chunks(const agents::GaussianPolicy& policy) {
  // kFisherChunk (256) samples per chunk: wide enough for efficient matrix products, many enough to
  // share out.
  constexpr Eigen::Index kChunk = kFisherChunk;
  auto split = [&](Eigen::Index total, std::vector<Chunk>& chunks) {
    const auto count = static_cast<std::size_t>((total + kChunk - 1) / kChunk);
    chunks.resize(count);
    for (std::size_t k = 0; k < count; ++k) {
      chunks[k].begin = static_cast<Eigen::Index>(k) * kChunk;
      chunks[k].size = std::min(kChunk, total - chunks[k].begin);
      chunks[k].product.resize(policy.param_count());
      chunks[k].risk.resize(static_cast<Eigen::Index>(constraints_.size()));
    }
  };
  split(samples_.states.cols(), chunks_);
  const Eigen::Index stride = fisher_stride(config_);
  fisher_source_ = &samples_.states;
  if (stride > 1) {
    const Eigen::Index kept = fisher_samples(config_, samples_.states.cols());
    fisher_states_.resize(samples_.states.rows(), kept);
    for (Eigen::Index j = 0; j < kept; ++j) fisher_states_.col(j) = samples_.states.col(j * stride);
    fisher_source_ = &fisher_states_;
  }
  split(fisher_source_->cols(), fisher_chunks_);
  for_each_index(fisher_chunks_.size(), [&](std::size_t k) {
    Chunk& c = fisher_chunks_[k];
    policy.forward(fisher_source_->middleCols(c.begin, c.size), c.ws);
  });
}

void Cpo::pooled_fisher(const agents::GaussianPolicy& policy, const Eigen::VectorXd& v,
                        Eigen::VectorXd& out) {
  for_each_index(fisher_chunks_.size(), [&](std::size_t k) {
    policy.fisher_vector_product_after_forward(v, 0.0, fisher_chunks_[k].ws, fisher_chunks_[k].product);
  });
  // Each chunk's product is the mean over its samples: weight by its share of the Fisher's samples.
  const auto total = static_cast<double>(fisher_source_->cols());
  out = config_.damping * v;
  for (const Chunk& c : fisher_chunks_) out.noalias() += (static_cast<double>(c.size) / total) * c.product;
}

void Cpo::pool(std::span<const LearnerBatch> batches, const StepPlan& plan) {
  samples_.gather(batches, &plan.risk_learners);
  const Eigen::Index total = samples_.size();
  in_reward_.assign(static_cast<std::size_t>(total), 1);
  reward_samples_ = total;
  bool subset = false;
  for (std::size_t i = 0; i < batches.size(); ++i) {
    if (plan.reward_learners[i] && !plan.risk_learners[i])
      throw std::logic_error("CPO step plan: a reward learner must also be a risk learner");
    subset = subset || (plan.risk_learners[i] && !plan.reward_learners[i]);
  }
  if (!subset) {
    samples_.standardize_advantages();  // over the whole pool
  } else {
    // Reward advantages standardized over the reward learners' samples (in pool order), 0 elsewhere.
    Eigen::Index at = 0;
    reward_samples_ = 0;
    double sum = 0.0, sum_sq = 0.0;
    for (std::size_t i = 0; i < batches.size(); ++i) {
      if (!plan.risk_learners[i]) continue;
      const Eigen::Index n = batches[i].samples->size();
      for (Eigen::Index k = 0; k < n; ++k) {
        const bool reward = plan.reward_learners[i] != 0;
        in_reward_[static_cast<std::size_t>(at + k)] = reward ? 1 : 0;
        if (!reward) continue;
        const double a = samples_.advantages(at + k);
        sum += a;
        sum_sq += a * a;
        ++reward_samples_;
      }
      at += n;
    }
    const double n = std::max<double>(static_cast<double>(reward_samples_), 1.0);
    const double mean = sum / n, sd = std::sqrt(std::max(0.0, sum_sq / n - mean * mean));
    for (Eigen::Index j = 0; j < total; ++j)
      samples_.advantages(j) =
          in_reward_[static_cast<std::size_t>(j)] ? (samples_.advantages(j) - mean) / (sd + 1e-8) : 0.0;
  }
  // Risk advantages only centred (their scale is the constraint's).
  if (total > 0)
    for (Eigen::VectorXd& a : samples_.risk_advantages) a.array() -= a.mean();
}

void Cpo::evaluate(const agents::GaussianPolicy& policy, double& reward_change, Eigen::VectorXd& risk_change,
                   double& kl) {
  const std::size_t m = constraints_.size();
  for_each_index(chunks_.size(), [&](std::size_t k) {
    Chunk& c = chunks_[k];
    const Eigen::VectorXd& log_probs = policy.log_prob(samples_.states.middleCols(c.begin, c.size),
                                                       samples_.actions.middleCols(c.begin, c.size), c.ws);
    c.reward = 0.0;
    c.risk.setZero();
    for (Eigen::Index i = 0; i < c.size; ++i) {
      const Eigen::Index j = c.begin + i;
      const double ratio = std::exp(log_probs(i) - samples_.old_log_probs(j));
      if (in_reward_[static_cast<std::size_t>(j)]) c.reward += (ratio - 1.0) * samples_.advantages(j);
      for (std::size_t r = 0; r < m; ++r)
        c.risk(static_cast<Eigen::Index>(r)) += (ratio - 1.0) * samples_.risk_advantages[r](j);
    }
    c.kl = static_cast<double>(c.size) *
           agents::GaussianPolicy::kl(samples_.old_mean.middleCols(c.begin, c.size),
                                      samples_.old_std.middleCols(c.begin, c.size), c.ws.mean, c.ws.stddev,
                                      c.kl_per_sample);
  });
  // The surrogates mean(rho A) minus their values at the old policy, mean(A); sums in chunk order.
  double reward = 0.0, kl_sum = 0.0;
  risk_change.setZero(static_cast<Eigen::Index>(m));
  for (const Chunk& c : chunks_) {
    reward += c.reward;
    risk_change += c.risk;
    kl_sum += c.kl;
  }
  const auto n = static_cast<double>(samples_.states.cols());
  reward_change = reward_samples_ > 0 ? reward / static_cast<double>(reward_samples_) : 0.0;
  risk_change /= n;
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
  const std::size_t m = constraints_.size();
  const auto mi = static_cast<Eigen::Index>(m);
  for (const LearnerBatch& b : batches)
    if (b.risk_advantages.size() != m || static_cast<std::size_t>(b.risk_estimates.size()) != m)
      throw std::invalid_argument(std::string(name()) + ": the samples carry " + std::to_string(b.risk_advantages.size()) +
                                  " risks, the algorithm has " + std::to_string(m) + " constraints");
  const Eigen::VectorXd limits = limits_of(constraints_);
  plan_step(batches, policy, plan_);
  pool(batches, plan_);
  const Eigen::VectorXd pooled_j_risk = samples_.risk_estimates;
  const Eigen::VectorXd c = (plan_.risk_estimates.size() == 0 ? pooled_j_risk : plan_.risk_estimates) - limits;
  const Eigen::VectorXd c_all = every_learner_risk(batches, mi) - limits;  // for the diagnostics
  const Eigen::Index total = samples_.states.cols();
  // trpo-lag: the multipliers move with the pool's J_risk first, then penalize the step's advantages.
  if (total > 0) penalty_.apply(pooled_j_risk, samples_.advantages, samples_.risk_advantages);

  MultiLinearizedProblem problem;
  problem.c = c;
  problem.delta = config_.max_kl;
  problem.r = Eigen::VectorXd::Zero(mi);
  problem.S = Eigen::MatrixXd::Zero(mi, mi);
  MultiLinearizedStep step;
  step.coef_b = step.nu = step.predicted_risk_change = Eigen::VectorXd::Zero(mi);
  CgResult cg_g;
  std::vector<CgResult> cg_b(m);
  Eigen::VectorXd risk_change = Eigen::VectorXd::Zero(mi);
  double reward_change = 0.0, kl = 0.0, fraction = 0.0;
  double step_norm = 0.0;  // Euclidean length of the accepted parameter change
  int trials = 0;
  if (total == 0) {
    step.cpo_case = CpoCase::kNoStep;
    step.reason = "no samples";
  } else {
    // g and the b_i at the old policy: one forward pass, 1 + m reverse passes (rho = 1, d rho = d log pi).
    const Eigen::Index params = policy.param_count();
    policy.log_prob(samples_.states, samples_.actions, ws_);
    weights_ = samples_.advantages / static_cast<double>(reward_samples_ > 0 ? reward_samples_ : total);
    g_.setZero(params);
    policy.log_prob_gradient_after_log_prob(samples_.actions, weights_, ws_, g_);
    risk_gradients(policy);

    // The Fisher-vector products of all solves reuse one forward pass per chunk of the pool.
    prepare_chunks(policy);
    bool finite = true;
    if (solves_fisher_exactly(config_, policy.action_dim(), fisher_source_->cols())) {
      // One factorization for g and every b_i (the one chunk's forward pass); the residuals are logged.
      std::vector<const Eigen::VectorXd*> rhs{&g_};
      std::vector<Eigen::VectorXd*> x{&x_g_};
      for (std::size_t k = 0; k < m; ++k) {
        if (!constrained_) {
          p_[k].setZero(params);
          continue;
        }
        rhs.push_back(&b_[k]);
        x.push_back(&p_[k]);
      }
      std::vector<CgResult> results(rhs.size());
      solve_fisher_exactly(policy, config_.damping, fisher_chunks_[0].ws, rhs, x, results.data(), true, exact_rhs_,
                           exact_x_, fisher_chunks_[0].product);
      cg_g = results[0];
      for (std::size_t k = 0; k + 1 < results.size(); ++k) cg_b[k] = results[1 + k];
      for (const CgResult& r : results) finite = finite && r.finite;
    } else {
      auto fvp = [&](const Eigen::VectorXd& v, Eigen::VectorXd& result) { pooled_fisher(policy, v, result); };
      cg_g = conjugate_gradient(fvp, g_, config_.cg_iterations, config_.cg_tolerance, x_g_, cg_ws_);
      finite = cg_g.finite;
      for (std::size_t k = 0; k < m; ++k) {
        if (constrained_ && b_[k].squaredNorm() > 0.0) {
          cg_b[k] = conjugate_gradient(fvp, b_[k], config_.cg_iterations, config_.cg_tolerance, p_[k], cg_ws_);
        } else {
          p_[k].setZero(params);
        }
        finite = finite && cg_b[k].finite;
      }
    }
    problem.q = g_.dot(x_g_);
    for (Eigen::Index j = 0; j < mi; ++j) problem.r(j) = g_.dot(p_[static_cast<std::size_t>(j)]);
    problem.S = risk_gram(b_, p_);
    if (!finite) {
      step.cpo_case = CpoCase::kInvalid;
      step.reason = "conjugate gradient produced a non-finite value";
    } else if (!constrained_) {
      step = as_multi(solve_trust_region_step(problem.q, problem.delta, config_.tolerances));
      step.coef_b = Eigen::VectorXd::Zero(mi);
      step.nu = step.predicted_risk_change = step.coef_b;
    } else if (plan_.recovery) {
      // The plan's recovery step (Parallel CPO: no feasible learner, or its rule's own test).
      step = planned_recovery_step(problem);
    } else if (m == 1) {
      LinearizedProblem one;
      one.q = problem.q;
      one.r = problem.r(0);
      one.s = problem.S(0, 0);
      one.c = c(0);
      one.delta = problem.delta;
      one.b_norm_sq = b_[0].squaredNorm();
      step = as_multi(solve_linearized_step(one, config_.tolerances));
    } else {
      step = solve_linearized_step(problem, config_.tolerances);
    }

    if (step.moves()) {
      step_ = step.coef_g * x_g_ + step.coef_b(0) * p_[0];  // one constraint: as it always was, to the bit
      for (std::size_t k = 1; k < m; ++k) step_ += step.coef_b(static_cast<Eigen::Index>(k)) * p_[k];
      theta_ = policy.params();
      const Eigen::VectorXd risk_allowance = (-c).cwiseMax(0.0);
      const char* rejection = "";
      double scale = 1.0;
      for (int j = 0; j < config_.line_search_steps; ++j, scale *= config_.line_search_ratio) {
        policy.params() = theta_ + scale * step_;
        ++trials;
        evaluate(policy, reward_change, risk_change, kl);
        if (!std::isfinite(reward_change) || !risk_change.allFinite() || !std::isfinite(kl)) {
          rejection = "non-finite surrogate or KL";
        } else if (kl > config_.max_kl) {
          rejection = "KL above max_kl";
        } else if (constrained_ && (risk_change.array() > risk_allowance.array()).any()) {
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
  e.reserve(16 + 2 * learners + (m - 1) * (10 + learners));
  e.emplace_back("feasible_learners", static_cast<double>(plan_.feasible_learners));
  e.emplace_back("c", c(0));
  e.emplace_back("q", problem.q);
  e.emplace_back("r", problem.r(0));
  e.emplace_back("s", problem.S(0, 0));
  e.emplace_back("case", static_cast<double>(static_cast<int>(step.cpo_case)));
  e.emplace_back("lambda", step.lambda);
  e.emplace_back("nu", step.nu(0));
  e.emplace_back("predicted_gain", step.predicted_gain);
  e.emplace_back("predicted_risk_change", step.predicted_risk_change(0));
  e.emplace_back("reward_surrogate_change", reward_change);
  e.emplace_back("risk_surrogate_change", risk_change(0));
  e.emplace_back("line_search_fraction", fraction);
  e.emplace_back("line_search_trials", static_cast<double>(trials));
  e.emplace_back("step_norm", step_norm);
  e.emplace_back("cg_residual_g", cg_g.residual_norm);
  e.emplace_back("cg_residual_b", cg_b[0].residual_norm);
  e.emplace_back("cg_iterations_g", static_cast<double>(cg_g.iterations));
  e.emplace_back("cg_iterations_b", static_cast<double>(cg_b[0].iterations));
  e.emplace_back("c_all", c_all(0));
  for (std::size_t i = 0; i < learners; ++i)
    e.emplace_back("c_" + std::to_string(i), batches[i].risk_estimates(0) - limits(0));
  for (std::size_t i = 0; i < learners; ++i) e.emplace_back("s_" + std::to_string(i), plan_.s_per_learner[i]);
  for (std::size_t k = 1; k < m; ++k) {  // the further constraints, suffixed
    const std::string x = constraints_.suffix(k);
    const auto ki = static_cast<Eigen::Index>(k);
    e.emplace_back("c" + x, c(ki));
    e.emplace_back("r" + x, problem.r(ki));
    e.emplace_back("s" + x, problem.S(ki, ki));
    e.emplace_back("nu" + x, step.nu(ki));
    e.emplace_back("predicted_risk_change" + x, step.predicted_risk_change(ki));
    e.emplace_back("risk_surrogate_change" + x, risk_change(ki));
    e.emplace_back("cg_residual_b" + x, cg_b[k].residual_norm);
    e.emplace_back("cg_iterations_b" + x, static_cast<double>(cg_b[k].iterations));
    e.emplace_back("c_all" + x, c_all(ki));
    for (std::size_t i = 0; i < learners; ++i)
      e.emplace_back("c_" + std::to_string(i) + x, batches[i].risk_estimates(ki) - limits(ki));
  }
  penalty_.append_diagnostics(e);
  return out;
}

const std::vector<std::string>& pcpo_rule_names() {
  static const std::vector<std::string> names{"paper", "constraint_from_all", "risk_from_all",
                                              "recovery_from_all"};
  return names;
}

const sim::KeyTable<PcpoSettings>& pcpo_keys() {
  static const sim::KeyTable<PcpoSettings> keys = [] {
    std::vector<std::pair<std::string, PcpoRule>> names;
    for (std::size_t i = 0; i < pcpo_rule_names().size(); ++i)
      names.emplace_back(pcpo_rule_names()[i], static_cast<PcpoRule>(i));
    return sim::KeyTable<PcpoSettings>().choice(
        "pcpo.rule", &PcpoSettings::rule, names,
        "which learners' samples Parallel CPO's step takes g, b, c and its recovery test from");
  }();
  return keys;
}

PcpoRule load_pcpo_rule(sim::Config& cfg) {
  PcpoSettings settings;
  pcpo_keys().read(cfg, settings);
  return settings.rule;
}

Pcpo::Pcpo(const CpoConfig& config, double risk_limit, PcpoRule rule)
    : Pcpo(config, Constraints::single(risk_limit), rule) {}

Pcpo::Pcpo(const CpoConfig& config, Constraints constraints, PcpoRule rule)
    : Cpo(config, std::move(constraints)), rule_(rule) {}

const Eigen::MatrixXd& Pcpo::learner_S(std::size_t i, const LearnerBatch& batch,
                                       const agents::GaussianPolicy& policy) {
  LearnerScratch& k = learner_scratch_[i];
  const std::size_t m = constraints().size();
  const auto mi = static_cast<Eigen::Index>(m);
  k.S.setZero(mi, mi);
  k.b.resize(m);
  k.p.resize(m);
  const agents::SampleSet& set = *batch.samples;
  const Eigen::Index n = set.size();
  if (n == 0) return k.S;
  // b_i: the risk surrogate's gradient with the risk advantages centred over this learner's samples.
  policy.log_prob(set.observations, set.actions, k.ws);
  bool any = false;
  for (std::size_t c = 0; c < m; ++c) {
    const double centre = batch.risk_advantages[c].mean();
    k.weights = (batch.risk_advantages[c].array() - centre) / static_cast<double>(n);
    k.b[c].setZero(policy.param_count());
    policy.log_prob_gradient_after_log_prob(set.actions, k.weights, k.ws, k.b[c]);
    any = any || k.b[c].squaredNorm() != 0.0;
  }
  if (!any) return k.S;
  // The Fisher on the learner's samples, or every k-th of them as for the step (cpo.fisher_fraction);
  // k.ws holds the forward pass of log_prob() above, which every product reuses when all are used.
  const auto stride = fisher_stride(config());
  agents::PolicyWorkspace* fisher_ws = &k.ws;
  if (stride > 1) {
    const Eigen::Index kept = fisher_samples(config(), n);
    k.fisher_states.resize(set.observations.rows(), kept);
    for (Eigen::Index j = 0; j < kept; ++j) k.fisher_states.col(j) = set.observations.col(j * stride);
    policy.forward(k.fisher_states, k.fisher_ws);
    fisher_ws = &k.fisher_ws;
  }
  if (solves_fisher_exactly(config(), policy.action_dim(), fisher_samples(config(), n))) {
    std::vector<const Eigen::VectorXd*> rhs;
    std::vector<Eigen::VectorXd*> x;
    for (std::size_t c = 0; c < m; ++c) {
      rhs.push_back(&k.b[c]);
      x.push_back(&k.p[c]);
    }
    std::vector<CgResult> results(m);
    solve_fisher_exactly(policy, config().damping, *fisher_ws, rhs, x, results.data(), false, k.exact_rhs, k.exact_x,
                         k.cg.product);
    for (std::size_t c = 0; c < m; ++c)
      if (!results[c].finite) k.p[c].setConstant(policy.param_count(), kNan);
    k.S = risk_gram(k.b, k.p);
    return k.S;
  }
  auto fvp = [&](const Eigen::VectorXd& v, Eigen::VectorXd& out) {
    policy.fisher_vector_product_after_forward(v, config().damping, *fisher_ws, out);
  };
  for (std::size_t c = 0; c < m; ++c) {
    if (k.b[c].squaredNorm() == 0.0) {
      k.p[c].setZero(policy.param_count());
      continue;
    }
    const CgResult cg = conjugate_gradient(fvp, k.b[c], config().cg_iterations, config().cg_tolerance, k.p[c], k.cg);
    if (!cg.finite) k.p[c].setConstant(policy.param_count(), kNan);
  }
  k.S = risk_gram(k.b, k.p);
  return k.S;
}

void Pcpo::plan_step(std::span<const LearnerBatch> batches, const agents::GaussianPolicy& policy,
                     StepPlan& plan) {
  const std::size_t n = batches.size();
  const auto m = static_cast<Eigen::Index>(constraints().size());
  const Eigen::VectorXd limits = limits_of(constraints());
  if (learner_scratch_.size() < n) learner_scratch_.resize(n);
  // Every learner's own problem, in parallel (each writes only its own entries). docs/paper.md, erratum
  // 1: infeasible iff c_i > 0 and c_i^2 / s_i > 2 delta (s_i = 0 when b_i is 0); with several
  // constraints, iff their nearest common point lies outside the trust region (cpo_multi_step.hpp).
  plan.s_per_learner.assign(n, kNan);
  plan.reward_learners.assign(n, 0);
  for_each_index(n, [&](std::size_t i) {
    const Eigen::MatrixXd& S = learner_S(i, batches[i], policy);
    plan.s_per_learner[i] = S(0, 0);
    const Eigen::VectorXd c = batches[i].risk_estimates - limits;
    plan.reward_learners[i] = S.allFinite() && linearized_feasible(c, S, config().max_kl) ? 1 : 0;
  });
  plan.feasible_learners = 0;
  for (const char f : plan.reward_learners) plan.feasible_learners += f ? 1 : 0;
  plan.risk_estimates.resize(0);
  plan.recovery = plan.feasible_learners == 0;  // none feasible: the recovery step on every sample
  if (rule_ == PcpoRule::kRecoveryFromAll && !plan.recovery) {
    // The pooled problem of every learner decides first: infeasible there, the recovery step.
    const std::vector<char> all(n, 1);
    const Eigen::VectorXd c_all = every_learner_risk(batches, m) - limits;
    const Eigen::MatrixXd S_all = pooled_S(batches, all, policy);
    plan.recovery = !(S_all.allFinite() && linearized_feasible(c_all, S_all, config().max_kl));
  }
  if (plan.recovery) {
    plan.reward_learners.assign(n, 1);
    plan.risk_learners.assign(n, 1);
    return;
  }
  switch (rule_) {
    case PcpoRule::kPaper:
    case PcpoRule::kRecoveryFromAll:
      plan.risk_learners = plan.reward_learners;
      break;
    case PcpoRule::kConstraintFromAll:
      plan.risk_learners = plan.reward_learners;
      plan.risk_estimates = every_learner_risk(batches, m);
      break;
    case PcpoRule::kRiskFromAll:
      plan.risk_learners.assign(n, 1);
      break;
  }
}

}  // namespace kerb::algorithms
